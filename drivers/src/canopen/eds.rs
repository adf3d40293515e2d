//! Electronic data sheets (CiA 306): the INI file that describes a device's
//! object dictionary. Parsed with `rust-ini`; every error names the file's
//! line and the key (or section) at fault.

use canopen_rs::{AccessType, Address, ByteString, DataType, Entry, ObjectDictionary, Value};
use ini::Ini;
use thiserror::Error;

/// Why an EDS could not be used.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum EdsError {
    /// The INI syntax itself is broken.
    #[error("{file}:{line}: EDS is not valid INI: {msg}")]
    Syntax {
        file: String,
        line: usize,
        msg: String,
    },
    /// A key is missing or its value cannot be used.
    #[error("{file}:{line}: [{section}] {key}: {msg}")]
    Key {
        file: String,
        line: usize,
        section: String,
        key: String,
        msg: String,
    },
    /// The object dictionary built from the EDS would not fit.
    #[error("{file}: the object dictionary holds at most {capacity} entries")]
    Full { file: String, capacity: usize },
}

/// One variable (a VAR object, or one sub-index of an ARRAY or RECORD).
#[derive(Debug, Clone, PartialEq)]
pub struct EdsVar {
    /// Object index.
    pub index: u16,
    /// Sub-index (0 for a VAR).
    pub sub: u8,
    /// ParameterName.
    pub name: String,
    /// DataType.
    pub data_type: DataType,
    /// AccessType (`rww` and `rwr` are read-write).
    pub access: AccessType,
    /// DefaultValue as written (may contain `$NODEID`).
    pub default: String,
    /// PDOMapping = 1?
    pub pdo_mappable: bool,
    /// Line of the object's section header in the file.
    pub line: usize,
}

/// A parsed EDS: the file's identity and its variables in index order.
#[derive(Debug, Clone, PartialEq)]
pub struct Eds {
    /// Where the EDS came from (for error messages).
    pub file: String,
    /// [DeviceInfo] ProductName.
    pub product_name: String,
    /// Every variable of the dictionary.
    pub vars: Vec<EdsVar>,
}

/// The line (1-based) of `[section]` in `text`, and of `key` in it if given.
fn locate(text: &str, section: &str, key: Option<&str>) -> usize {
    let mut in_section = false;
    let mut section_line = 0;
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            if in_section {
                break;
            }
            in_section = name.trim().eq_ignore_ascii_case(section);
            if in_section {
                section_line = i + 1;
                if key.is_none() {
                    return section_line;
                }
            }
        } else if in_section {
            if let (Some(k), Some((lhs, _))) = (key, line.split_once('=')) {
                if lhs.trim().eq_ignore_ascii_case(k) {
                    return i + 1;
                }
            }
        }
    }
    section_line
}

/// Parse an integer as EDS writes them: decimal, `0x` hex or leading-zero octal.
pub fn parse_int(s: &str) -> Option<i128> {
    let s = s.trim();
    let (neg, body) = match s.strip_prefix('-') {
        Some(b) => (true, b),
        None => (false, s),
    };
    let v = if let Some(h) = body.strip_prefix("0x").or_else(|| body.strip_prefix("0X")) {
        i128::from_str_radix(h, 16).ok()?
    } else if body.len() > 1 && body.starts_with('0') {
        i128::from_str_radix(&body[1..], 8).ok()?
    } else {
        body.parse::<i128>().ok()?
    };
    Some(if neg { -v } else { v })
}

impl Eds {
    /// Parse the EDS text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Eds, EdsError> {
        let ini = Ini::load_from_str(text).map_err(|e| EdsError::Syntax {
            file: file.to_string(),
            line: e.line + 1,
            msg: e.msg.to_string(),
        })?;
        let key_err = |section: &str, key: &str, msg: String| EdsError::Key {
            file: file.to_string(),
            line: locate(text, section, Some(key)),
            section: section.to_string(),
            key: key.to_string(),
            msg,
        };
        let get = |section: &str, key: &str| -> Option<String> {
            let props = ini.iter().find_map(|(name, p)| {
                name.filter(|n| n.eq_ignore_ascii_case(section)).map(|_| p)
            })?;
            props
                .iter()
                .find(|(k, _)| k.eq_ignore_ascii_case(key))
                .map(|(_, v)| v.trim().to_string())
        };
        let product_name = get("DeviceInfo", "ProductName").unwrap_or_default();
        let mut vars = Vec::new();
        for list in ["MandatoryObjects", "OptionalObjects", "ManufacturerObjects"] {
            let Some(count) = get(list, "SupportedObjects") else {
                continue;
            };
            let n = parse_int(&count).ok_or_else(|| {
                key_err(
                    list,
                    "SupportedObjects",
                    format!("'{count}' is not a number"),
                )
            })?;
            for i in 1..=n {
                let key = i.to_string();
                let idx_s = get(list, &key).ok_or_else(|| {
                    key_err(list, &key, format!("missing: SupportedObjects says {n}"))
                })?;
                let index = parse_int(&idx_s)
                    .and_then(|v| u16::try_from(v).ok())
                    .ok_or_else(|| {
                        key_err(list, &key, format!("'{idx_s}' is not an object index"))
                    })?;
                Self::object(&get, &key_err, text, index, &mut vars)?;
            }
        }
        vars.sort_by_key(|v| (v.index, v.sub));
        Ok(Eds {
            file: file.to_string(),
            product_name,
            vars,
        })
    }

    fn object(
        get: &dyn Fn(&str, &str) -> Option<String>,
        key_err: &dyn Fn(&str, &str, String) -> EdsError,
        text: &str,
        index: u16,
        vars: &mut Vec<EdsVar>,
    ) -> Result<(), EdsError> {
        let section = format!("{index:04X}");
        let object_type = match get(&section, "ObjectType") {
            None => 7,
            Some(s) => parse_int(&s)
                .ok_or_else(|| key_err(&section, "ObjectType", format!("'{s}' is not a number")))?,
        };
        match object_type {
            7 => vars.push(Self::parse_var(get, key_err, text, &section, index, 0)?),
            8 | 9 => {
                let sub_number = get(&section, "SubNumber")
                    .ok_or_else(|| key_err(&section, "SubNumber", "missing".to_string()))?;
                let n = parse_int(&sub_number).ok_or_else(|| {
                    key_err(
                        &section,
                        "SubNumber",
                        format!("'{sub_number}' is not a number"),
                    )
                })?;
                let mut found = 0;
                for sub in 0..=255u8 {
                    let s = format!("{index:04X}sub{sub:X}");
                    if get(&s, "ParameterName").is_some() || get(&s, "DataType").is_some() {
                        vars.push(Self::parse_var(get, key_err, text, &s, index, sub)?);
                        found += 1;
                    }
                }
                if found != n {
                    return Err(key_err(
                        &section,
                        "SubNumber",
                        format!("says {n} sub-indices, the file has {found}"),
                    ));
                }
            }
            other => {
                return Err(key_err(
                    &section,
                    "ObjectType",
                    format!("0x{other:X} is not VAR (7), ARRAY (8) or RECORD (9)"),
                ))
            }
        }
        Ok(())
    }

    fn parse_var(
        get: &dyn Fn(&str, &str) -> Option<String>,
        key_err: &dyn Fn(&str, &str, String) -> EdsError,
        text: &str,
        section: &str,
        index: u16,
        sub: u8,
    ) -> Result<EdsVar, EdsError> {
        if locate(text, section, None) == 0 {
            return Err(key_err(
                section,
                "ParameterName",
                "section missing".to_string(),
            ));
        }
        let need = |key: &str| {
            get(section, key).ok_or_else(|| key_err(section, key, "missing".to_string()))
        };
        let name = need("ParameterName")?;
        let dt_s = need("DataType")?;
        let data_type = parse_int(&dt_s)
            .and_then(|v| u16::try_from(v).ok())
            .and_then(DataType::from_index)
            .ok_or_else(|| {
                key_err(
                    section,
                    "DataType",
                    format!("'{dt_s}' is not a supported CiA 301 data type"),
                )
            })?;
        let acc_s = need("AccessType")?;
        let access = match acc_s.to_ascii_lowercase().as_str() {
            "ro" => AccessType::Ro,
            "wo" => AccessType::Wo,
            "rw" | "rww" | "rwr" => AccessType::Rw,
            "const" => AccessType::Const,
            _ => {
                return Err(key_err(
                    section,
                    "AccessType",
                    format!("'{acc_s}' is not ro, wo, rw, rwr, rww or const"),
                ))
            }
        };
        let default = get(section, "DefaultValue").unwrap_or_default();
        let pdo_mappable = match get(section, "PDOMapping").as_deref() {
            None | Some("0") => false,
            Some("1") => true,
            Some(other) => {
                return Err(key_err(
                    section,
                    "PDOMapping",
                    format!("'{other}' is not 0 or 1"),
                ))
            }
        };
        let var = EdsVar {
            index,
            sub,
            name,
            data_type,
            access,
            default,
            pdo_mappable,
            line: locate(text, section, None),
        };
        // Check the default now, with a node ID of 1, so that a bad value is
        // reported at parse time with its line.
        var.value(1)
            .map_err(|msg| key_err(section, "DefaultValue", msg))?;
        Ok(var)
    }

    /// Read and parse an EDS file.
    pub fn load(path: &std::path::Path) -> Result<Eds, EdsError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| EdsError::Syntax {
            file: file.clone(),
            line: 0,
            msg: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, &file)
    }

    /// The variable at `index`/`sub`.
    pub fn var(&self, index: u16, sub: u8) -> Option<&EdsVar> {
        self.vars.iter().find(|v| v.index == index && v.sub == sub)
    }

    /// The object dictionary of node `node_id` with every default value.
    pub fn dictionary<const N: usize>(&self, node_id: u8) -> Result<ObjectDictionary<N>, EdsError> {
        let mut od = ObjectDictionary::new();
        for v in &self.vars {
            let value = v.value(node_id).map_err(|msg| EdsError::Key {
                file: self.file.clone(),
                line: v.line,
                section: format!("{:04X}sub{:X}", v.index, v.sub),
                key: "DefaultValue".into(),
                msg,
            })?;
            od.insert(
                Address::new(v.index, v.sub),
                Entry {
                    value,
                    access: v.access,
                },
            )
            .map_err(|_| EdsError::Full {
                file: self.file.clone(),
                capacity: N,
            })?;
        }
        Ok(od)
    }
}

impl EdsVar {
    /// The default value for node `node_id` (`$NODEID` substituted).
    pub fn value(&self, node_id: u8) -> Result<Value, String> {
        let raw = self.default.trim();
        let text_types = matches!(
            self.data_type,
            DataType::VisibleString | DataType::OctetString | DataType::Domain
        );
        if text_types {
            let s = ByteString::from_str(raw).map_err(|_| format!("'{raw}' is too long"))?;
            return Ok(match self.data_type {
                DataType::VisibleString => Value::VisibleString(s),
                DataType::OctetString => Value::OctetString(s),
                _ => Value::Domain(s),
            });
        }
        if matches!(self.data_type, DataType::Real32 | DataType::Real64) {
            let x: f64 = if raw.is_empty() {
                0.0
            } else {
                raw.parse()
                    .map_err(|_| format!("'{raw}' is not a number"))?
            };
            return Ok(match self.data_type {
                DataType::Real32 => Value::Real32(x as f32),
                _ => Value::Real64(x),
            });
        }
        let mut total: i128 = 0;
        if !raw.is_empty() {
            for term in raw.split('+') {
                let t = term.trim();
                total += if t.eq_ignore_ascii_case("$NODEID") {
                    i128::from(node_id)
                } else {
                    parse_int(t).ok_or_else(|| format!("'{raw}' is not a number"))?
                };
            }
        }
        let range = || format!("{total} is out of range for {:?}", self.data_type);
        Ok(match self.data_type {
            DataType::Boolean => Value::Boolean(total != 0),
            DataType::Integer8 => Value::Integer8(i8::try_from(total).map_err(|_| range())?),
            DataType::Integer16 => Value::Integer16(i16::try_from(total).map_err(|_| range())?),
            DataType::Integer32 => Value::Integer32(i32::try_from(total).map_err(|_| range())?),
            DataType::Integer64 => Value::Integer64(i64::try_from(total).map_err(|_| range())?),
            DataType::Unsigned8 => Value::Unsigned8(u8::try_from(total).map_err(|_| range())?),
            DataType::Unsigned16 => Value::Unsigned16(u16::try_from(total).map_err(|_| range())?),
            DataType::Unsigned32 => Value::Unsigned32(u32::try_from(total).map_err(|_| range())?),
            DataType::Unsigned64 => Value::Unsigned64(u64::try_from(total).map_err(|_| range())?),
            other => return Err(format!("data type {other:?} is not supported")),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DRIVE: &str = include_str!("../../../eds/hilbench-drive.eds");

    #[test]
    fn the_drive_eds_parses_and_builds_a_dictionary() {
        let eds = Eds::parse(DRIVE, "hilbench-drive.eds").unwrap();
        let od = eds.dictionary::<160>(5).unwrap();
        assert_eq!(
            od.read(Address::new(0x1000, 0)),
            Ok(Value::Unsigned32(0x0002_0192))
        );
        // $NODEID+0x180 resolved for node 5.
        assert_eq!(
            od.read(Address::new(0x1800, 1)),
            Ok(Value::Unsigned32(0x185))
        );
        assert!(eds.var(0x6041, 0).map(|v| v.pdo_mappable).unwrap_or(false));
        assert!(!eds.var(0x1018, 1).map(|v| v.pdo_mappable).unwrap_or(true));
    }

    fn bad(text: &str) -> EdsError {
        match Eds::parse(text, "bad.eds") {
            Err(e) => e,
            Ok(_) => panic!("accepted a malformed EDS"),
        }
    }

    #[test]
    fn malformed_eds_names_line_and_key() {
        let text = "[DeviceInfo]\nProductName=x\n\n[MandatoryObjects]\nSupportedObjects=1\n1=0x1000\n\n[1000]\nParameterName=Device type\nObjectType=0x7\nDataType=0x0007\nAccessType=rx\nDefaultValue=0\n";
        let e = bad(text);
        let msg = e.to_string();
        assert!(
            msg.contains("bad.eds:12") && msg.contains("AccessType"),
            "{msg}"
        );

        let e = bad(&text
            .replace("AccessType=rx", "AccessType=ro")
            .replace("DefaultValue=0", "DefaultValue=zz"));
        assert!(
            e.to_string().contains("bad.eds:13") && e.to_string().contains("DefaultValue"),
            "{e}"
        );

        let e = bad(&text.replace("1=0x1000", "1=0x2000"));
        assert!(e.to_string().contains("[2000]"), "{e}");

        // An unclosed section header: rust-ini reports where it ran out.
        let e = bad("[DeviceInfo\nProductName=x\n");
        assert!(matches!(e, EdsError::Syntax { line: 1..=4, .. }), "{e:?}");
        assert!(e.to_string().starts_with("bad.eds:"), "{e}");

        let e = bad(&text.replace("AccessType=rx", "AccessType=ro").replace(
            "DataType=0x0007",
            "DataType=0x0007\nDefaultValue=0x1FFFFFFFF",
        ));
        assert!(e.to_string().contains("DefaultValue"), "{e}");
    }

    #[test]
    fn integers_in_eds_notation() {
        assert_eq!(parse_int("0x1A"), Some(26));
        assert_eq!(parse_int("017"), Some(15));
        assert_eq!(parse_int("-5"), Some(-5));
        assert_eq!(parse_int("12z"), None);
    }
}
