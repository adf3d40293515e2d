//! Unit tests of the batch script and of the parsers of Slurm's output (the
//! sample lines are what Slurm 22.05 printed on tests/slurm/cluster.sh's cluster).

use super::*;

fn job(indices: Vec<usize>, max_parallel: usize) -> ArrayJob {
    ArrayJob {
        name: "hilbench mc/1".into(),
        bench_exe: PathBuf::from("/opt/hil bench/bench"),
        args: vec![
            "sweep".into(),
            "autopilot-monte-carlo".into(),
            "--set".into(),
            "label=it's a test".into(),
            "--out".into(),
            "/shared/out dir".into(),
        ],
        indices,
        max_parallel,
        log_dir: PathBuf::from("/shared/out dir/logs"),
        workdir: PathBuf::from("/shared/repo"),
    }
}

/// The `#SBATCH` lines of a script, as (option, value).
fn sbatch_lines(script: &str) -> Vec<(String, String)> {
    script
        .lines()
        .filter_map(|l| l.strip_prefix("#SBATCH "))
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

#[test]
fn index_lists_compress_runs_and_sort_and_dedup() {
    assert_eq!(compress_indices(&[0, 1, 2, 3]), "0-3");
    assert_eq!(compress_indices(&[7, 3, 2, 1, 0, 9, 10, 3]), "0-3,7,9-10");
    assert_eq!(compress_indices(&[5]), "5");
    assert_eq!(compress_indices(&[4, 6, 8]), "4,6,8");
    assert_eq!(compress_indices(&[]), "");
    // Round trip through the parser, on an irregular set.
    let set: Vec<usize> = (0..200).filter(|i| i % 7 != 3 && i % 11 != 0).collect();
    assert_eq!(parse_indices(&compress_indices(&set)), Some(set));
}

#[test]
fn index_lists_parse_slurm_syntax() {
    assert_eq!(parse_indices("1-5%1"), Some(vec![1, 2, 3, 4, 5]));
    assert_eq!(parse_indices("[0-3,7]"), Some(vec![0, 1, 2, 3, 7]));
    assert_eq!(parse_indices("1-9:4"), Some(vec![1, 5, 9]));
    assert_eq!(parse_indices("12"), Some(vec![12]));
    assert_eq!(parse_indices("N/A"), None);
    assert_eq!(parse_indices("5-2"), None);
    assert_eq!(parse_indices("1-4:0"), None);
}

#[test]
fn shell_quoting_survives_bash() {
    for s in [
        "plain",
        "k=v",
        "with space",
        "it's",
        "$HOME `x` \"q\" \\ ;|&",
        "",
    ] {
        let out = std::process::Command::new("bash")
            .args(["-c", &format!("printf %s {}", shell_quote(s))])
            .output()
            .expect("bash runs");
        assert_eq!(String::from_utf8_lossy(&out.stdout), s, "quoting {s:?}");
    }
    assert_eq!(shell_quote("draws=16"), "draws=16");
    assert_eq!(shell_quote("a b"), "'a b'");
}

#[test]
fn batch_script_has_array_throttle_logs_and_the_point_command() {
    let s = batch_script(&job(vec![0, 1, 2, 3, 7], 2));
    assert!(s.starts_with("#!/bin/bash\n"));
    let lines = sbatch_lines(&s);
    let get = |k: &str| {
        lines
            .iter()
            .find(|(kk, _)| kk == k)
            .map(|(_, v)| v.clone())
            .unwrap_or_default()
    };
    assert_eq!(get("--array"), "0-3,7%2");
    assert_eq!(get("--job-name"), "hilbench_mc_1");
    assert_eq!(get("--output"), "\"/shared/out dir/logs/%a.log\"");
    assert_eq!(get("--error"), get("--output"));
    assert_eq!(get("--chdir"), "\"/shared/repo\"");
    assert!(s.contains(
        "exec '/opt/hil bench/bench' sweep autopilot-monte-carlo --set 'label=it'\\''s a test' \
         --out '/shared/out dir' --point \"$SLURM_ARRAY_TASK_ID\"\n"
    ));
    // No throttle when max_parallel is 0.
    let s = batch_script(&job(vec![3, 4], 0));
    assert!(s.contains("#SBATCH --array=3-4\n"));
}

#[test]
fn batch_script_task_command_runs_with_the_right_argv() {
    // Run the script's exec line under bash with a fake bench that prints its argv.
    let dir = tempfile::tempdir().expect("tempdir");
    let fake = dir.path().join("fake bench");
    std::fs::write(
        &fake,
        "#!/bin/bash\nfor a in \"$@\"; do echo \"<$a>\"; done\n",
    )
    .expect("write");
    std::process::Command::new("chmod")
        .args(["+x", &fake.to_string_lossy()])
        .status()
        .expect("chmod");
    let mut j = job(vec![0], 1);
    j.bench_exe = fake;
    let s = batch_script(&j);
    let out = std::process::Command::new("bash")
        .args(["-c", &s])
        .env("SLURM_ARRAY_TASK_ID", "42")
        .output()
        .expect("bash runs");
    assert_eq!(
        String::from_utf8_lossy(&out.stdout),
        "<sweep>\n<autopilot-monte-carlo>\n<--set>\n<label=it's a test>\n<--out>\n\
         </shared/out dir>\n<--point>\n<42>\n"
    );
}

#[test]
fn invalid_jobs_are_refused_naming_the_field() {
    let e = validate(&job(vec![], 1)).expect_err("empty");
    assert!(e.to_string().contains("empty array"), "{e}");
    let mut j = job(vec![1], 1);
    j.log_dir = PathBuf::from("/tmp/50%/logs");
    let e = validate(&j).expect_err("percent");
    assert!(e.to_string().contains("log_dir /tmp/50%/logs"), "{e}");
    let mut j = job(vec![1], 1);
    j.workdir = PathBuf::from("/tmp/\"x\"");
    assert!(validate(&j)
        .expect_err("quote")
        .to_string()
        .contains("workdir"));
    assert!(validate(&job(vec![1], 1)).is_ok());
}

#[test]
fn dry_run_returns_the_script_without_slurm() {
    let j = job(vec![0, 1], 1);
    let opts = SlurmOptions {
        dry_run: true,
        ..SlurmOptions::default()
    };
    let out = submit_and_wait(&j, &opts).expect("dry run");
    assert_eq!(out.job_id, None);
    assert_eq!(out.script, batch_script(&j));
    assert!(out.tasks.is_empty());
}

#[test]
fn squeue_output_parses_states_exit_codes_and_signals() {
    let text = "7|COMPLETED|None|0|\n\
                2|FAILED|NonZeroExitCode|768|\n\
                0|FAILED|JobLaunchFailure|9|\n\
                3|RUNNING|None|0|\n\
                1-5%1|PENDING|JobArrayTaskLimit|0|\n\
                6|CANCELLED|None|15|\n";
    let t = parse_squeue(text).expect("parses");
    assert_eq!(t.len(), 10);
    assert_eq!(t[0].index, 7);
    assert_eq!(t[0].state, TaskState::Completed);
    assert_eq!(t[0].exit_code, Some(0));
    assert_eq!(t[1].state, TaskState::Failed);
    assert_eq!(t[1].exit_code, Some(3));
    assert_eq!(t[1].reason, "NonZeroExitCode");
    assert_eq!((t[2].exit_code, t[2].signal), (None, Some(9)));
    assert_eq!(t[3].state, TaskState::Running);
    assert_eq!(t[3].exit_code, None, "no exit code while running");
    let pending: Vec<usize> = t[4..9].iter().map(|t| t.index).collect();
    assert_eq!(pending, vec![1, 2, 3, 4, 5]);
    assert!(t[4..9].iter().all(|t| t.state == TaskState::Pending));
    assert_eq!(t[9].state, TaskState::Cancelled);
    assert_eq!(t[9].signal, Some(15));
    assert!(parse_squeue("garbage\n").is_err());
    assert!(parse_squeue("x|RUNNING|None|0|\n").is_err());
    assert_eq!(parse_squeue("\n"), Ok(vec![]));
}

#[test]
fn slurm_state_names_map_to_final_or_not() {
    assert!(!TaskState::from_slurm("PENDING").is_final());
    assert!(!TaskState::from_slurm("COMPLETING").is_final());
    assert_eq!(
        TaskState::from_slurm("CANCELLED by 0"),
        TaskState::Cancelled
    );
    assert_eq!(TaskState::from_slurm("CANCELLED+"), TaskState::Cancelled);
    assert_eq!(
        TaskState::from_slurm("BOOT_FAIL"),
        TaskState::OtherFinal("BOOT_FAIL".into())
    );
    assert!(TaskState::from_slurm("BOOT_FAIL").is_final());
}

#[test]
fn sacct_and_sbatch_output_parse() {
    let t = parse_sacct(
        "12_0|COMPLETED|0:0\n12_0.batch|COMPLETED|0:0\n12_1|FAILED|2:0\n12_2|CANCELLED by 0|0:15\n12_[3-4]|PENDING|0:0\n",
    );
    let got: Vec<(usize, TaskState, Option<i32>, Option<i32>)> = t
        .into_iter()
        .map(|t| (t.index, t.state, t.exit_code, t.signal))
        .collect();
    assert_eq!(
        got,
        vec![
            (0, TaskState::Completed, Some(0), None),
            (1, TaskState::Failed, Some(2), None),
            (2, TaskState::Cancelled, None, Some(15)),
            (3, TaskState::Pending, Some(0), None),
            (4, TaskState::Pending, Some(0), None),
        ]
    );
    assert_eq!(parse_sbatch_id("123\n"), Some(123));
    assert_eq!(parse_sbatch_id("456;cluster\n"), Some(456));
    assert_eq!(parse_sbatch_id("sbatch: error\n"), None);
}

/// A folder of fake Slurm tools: each prints `out` on stdout and exits `rc`.
fn fake_tools(dir: &Path, tools: &[(&str, &str, i32)]) {
    for (name, out, rc) in tools {
        let p = dir.join(name);
        std::fs::write(&p, format!("#!/bin/sh\necho '{out}'\nexit {rc}\n")).expect("write");
        std::process::Command::new("chmod")
            .args(["+x", &p.to_string_lossy()])
            .status()
            .expect("chmod");
    }
}

#[test]
fn not_reachable_names_what_was_tried_and_suggests_local() {
    // No Slurm tools at all.
    let empty = tempfile::tempdir().expect("tempdir");
    let e = check_reachable_in(Some(empty.path().as_os_str())).expect_err("no sbatch");
    let m = e.to_string();
    assert!(
        m.contains("`sbatch` on PATH") && m.contains("--executor local"),
        "{m}"
    );
    // Tools present, controller down.
    let dir = tempfile::tempdir().expect("tempdir");
    let ok = [("sbatch", "", 0), ("squeue", "", 0), ("scancel", "", 0)];
    fake_tools(dir.path(), &ok);
    fake_tools(
        dir.path(),
        &[
            (
                "scontrol",
                "Slurmctld(primary) at vm is DOWN\n***\n** RESTORE SLURMCTLD DAEMON TO SERVICE **",
                1,
            ),
            ("sinfo", "vm idle", 0),
        ],
    );
    let e = check_reachable_in(Some(dir.path().as_os_str())).expect_err("down");
    let m = e.to_string();
    assert!(
        m.contains("`scontrol ping`")
            && m.contains("is DOWN")
            && !m.contains("RESTORE")
            && m.contains("--executor local"),
        "{m}"
    );
    // Controller up, no nodes.
    fake_tools(
        dir.path(),
        &[
            ("scontrol", "Slurmctld(primary) at vm is UP", 0),
            ("sinfo", "", 0),
        ],
    );
    let e = check_reachable_in(Some(dir.path().as_os_str())).expect_err("no node");
    assert!(e.to_string().contains("lists no node"), "{e}");
    // Everything answers.
    fake_tools(dir.path(), &[("sinfo", "vm idle", 0)]);
    assert!(check_reachable_in(Some(dir.path().as_os_str())).is_ok());
}
