#!/usr/bin/env bash
# Install what hilbench needs on a fresh Debian/Ubuntu machine (idempotent).
# Debian packages: OpenBLAS + gfortran runtime for clarabel's SDP cones,
# rt-tests (cyclictest) and can-utils for the benchmarks and the vcan guest,
# qemu and friends for the kernel-vcan guest. PyPI: the outside peers the
# tests check against (python-can, cantools, mcap, msgpack; numpy and scipy
# for the FRF cross-check, python-control for the robust-design checks). fontconfig/freetype and DejaVu: text in the Bode plots.
# slurmctld, slurmd, slurm-client, munge: the one-node Slurm cluster of tests/slurm/cluster.sh (docs/slurm.md).
set -euo pipefail
APT_PKGS=(libopenblas-dev libgfortran-12-dev pkg-config rt-tests can-utils qemu-system-x86 busybox-static kmod cpio iproute2 gcc libfontconfig1-dev libfreetype-dev fonts-dejavu-core slurmctld slurmd slurm-client munge)
missing=()
for p in "${APT_PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  echo "setup: installing ${missing[*]}" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
PY_PKGS=(python-can msgpack cantools mcap numpy scipy control canopen cvxpy clarabel)
if ! python3 -c "import can, msgpack, cantools, mcap, numpy, scipy, control, canopen, cvxpy, clarabel" 2>/dev/null; then
  echo "setup: pip install ${PY_PKGS[*]}" >&2
  python3 -m pip install -q --disable-pip-version-check "${PY_PKGS[@]}"
fi
