//! The one typed configuration of gridslam. Every stage owns its parameter struct (with
//! documented defaults); this file only gathers them, one section per concern, the KITTI mode
//! included. `gridslam config` prints the defaults as commented TOML, and `--config FILE`
//! (for `run` and `kitti` alike) overrides any subset of them.

use crate::error::{Error, Result, WithPath};
use crate::loop_closing::LoopClosureConfig;
use crate::maps::MappingConfig;
use crate::matching::{IcpParams, ScanToMapParams};
use crate::pipeline::kitti::KittiConfig;
use crate::validate::{ConfigError, Validate};
use documented::DocumentedFields;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

/// All parameters of `gridslam run` and `gridslam kitti`, one section per stage.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub dataset: crate::dataset::DatasetConfig,
    pub odometry: crate::odometry::OdometryConfig,
    pub matching: ScanToMapParams,
    pub prediction: crate::matching::motion::PredictionConfig,
    pub loop_closure: LoopClosureConfig,
    pub mapping: MappingConfig,
    pub texture: crate::maps::texture::TextureConfig,
    /// `gridslam kitti` (3D): its registration and loop closing have their own defaults.
    pub kitti: KittiConfig,
}

impl Config {
    /// The defaults, overridden by `path` when given. The file is layered over the defaults
    /// table by table, so a key left out keeps the default of its section (KITTI's nested
    /// sections keep KITTI's defaults, not the 2D ones of the same struct).
    pub fn load(path: Option<&Path>) -> Result<Self> {
        let Some(path) = path else {
            return Ok(Self::default());
        };
        let text = std::fs::read_to_string(path).with_path(path)?;
        Self::from_toml_str(&text).map_err(|e| Error::file(path, e))
    }

    /// [`Config::load`] of the text of a file: the merged configuration, every value
    /// range-checked. Errors are one line: a syntax or type error names the line and key, an
    /// unknown key its section and the closest valid key, a bad value its section, key, value
    /// and allowed range.
    pub fn from_toml_str(text: &str) -> std::result::Result<Self, String> {
        let overrides: toml::Table = toml::from_str(text).map_err(|e| located(text, &e))?;
        check_keys(text, &overrides, "")?;
        let mut merged = toml::Table::try_from(Self::default())
            .map_err(|e| format!("the default configuration: {e}"))?;
        merge_tables(&mut merged, overrides);
        let config: Self =
            toml::Value::Table(merged)
                .try_into()
                .map_err(|e: toml::de::Error| {
                    // The merged table has no positions: the text alone (over the 2D defaults) names
                    // the same type error with its line.
                    match toml::from_str::<Self>(text) {
                        Err(located_error) => located(text, &located_error),
                        Ok(_) => e.message().to_string(),
                    }
                })?;
        config.validate().map_err(|e| e.to_string())?;
        Ok(config)
    }

    /// Checks every value of every section (see [`crate::validate`]).
    pub fn validate(&self) -> std::result::Result<(), ConfigError> {
        self.dataset.check("dataset")?;
        self.odometry.check("odometry")?;
        self.matching.check("matching")?;
        self.prediction.check("prediction")?;
        self.loop_closure.check("loop_closure")?;
        self.mapping.check("mapping")?;
        self.texture.check("texture")?;
        self.kitti.check("kitti")
    }

    /// The configuration as TOML with each field's documentation as a comment.
    pub fn documented_toml(&self) -> String {
        let mut out = String::from(
            "# gridslam configuration: every value shown is the default.\n\
             # Pass a file with any subset of these to `gridslam run --config FILE`.\n",
        );
        section(&mut out, "dataset", &self.dataset);
        section(&mut out, "odometry", &self.odometry);
        matching_sections(&mut out, "matching", &self.matching);
        section(&mut out, "prediction", &self.prediction);
        loop_closure_sections(&mut out, "loop_closure", &self.loop_closure);
        section(&mut out, "mapping", &self.mapping);
        section(&mut out, "texture", &self.texture);
        section(&mut out, "texture.calibration", &self.texture.calibration);
        let kitti = &self.kitti;
        section(&mut out, "kitti", kitti);
        matching_sections(&mut out, "kitti.registration", &kitti.registration);
        section(&mut out, "kitti.bev", &kitti.bev);
        loop_closure_sections(&mut out, "kitti.loop_closure", &kitti.loop_closure);
        out
    }
}

/// `[name]` and its sub-sections of a scan-to-map configuration.
fn matching_sections(out: &mut String, name: &str, params: &ScanToMapParams) {
    section(out, name, params);
    section(out, &format!("{name}.voxels"), &params.voxels);
    section(out, &format!("{name}.keyframes"), &params.keyframes);
    section(out, &format!("{name}.registration"), &params.registration);
    section(out, &format!("{name}.gate"), &params.gate);
    section(out, &format!("{name}.plausibility"), &params.plausibility);
    section(out, &format!("{name}.retry"), &params.retry);
    section::<IcpParams>(out, &format!("{name}.icp"), &params.icp);
    section(out, &format!("{name}.correlative"), &params.correlative);
}

/// `[name]` and its sub-sections of a loop-closing configuration.
fn loop_closure_sections(out: &mut String, name: &str, config: &LoopClosureConfig) {
    section(out, name, config);
    section(out, &format!("{name}.keyframes"), &config.keyframes);
    section(out, &format!("{name}.candidates"), &config.candidates);
    section(out, &format!("{name}.verification"), &config.verification);
    section(out, &format!("{name}.gate"), &config.gate);
    section(out, &format!("{name}.consistency"), &config.consistency);
    section(out, &format!("{name}.edges"), &config.edges);
    section(out, &format!("{name}.optimizer"), &config.optimizer);
}

/// The top-level sections.
const SECTIONS: &[&str] = &[
    "dataset",
    "odometry",
    "matching",
    "prediction",
    "loop_closure",
    "mapping",
    "texture",
    "kitti",
];

/// The keys of the section at `path` (dotted, "" = top level); `None` for a path that is not
/// a section.
fn fields_of(path: &str) -> Option<&'static [&'static str]> {
    use crate::loop_closing::config as lc;
    let loop_sub = path
        .strip_prefix("kitti.")
        .unwrap_or(path)
        .strip_prefix("loop_closure");
    if let Some(sub) = loop_sub {
        return match sub {
            "" => Some(LoopClosureConfig::FIELD_NAMES),
            ".keyframes" => Some(lc::KeyframeConfig::FIELD_NAMES),
            ".candidates" => Some(lc::CandidateConfig::FIELD_NAMES),
            ".verification" => Some(lc::VerificationConfig::FIELD_NAMES),
            ".gate" => Some(lc::GateConfig::FIELD_NAMES),
            ".consistency" => Some(lc::ConsistencyConfig::FIELD_NAMES),
            ".edges" => Some(lc::EdgeConfig::FIELD_NAMES),
            ".optimizer" => Some(crate::graph::OptimizerConfig::FIELD_NAMES),
            _ => None,
        };
    }
    let matching_sub = path
        .strip_prefix("matching")
        .or_else(|| path.strip_prefix("kitti.registration"));
    if let Some(sub) = matching_sub {
        return matching_fields_of(sub);
    }
    Some(match path {
        "" => SECTIONS,
        "dataset" => crate::dataset::DatasetConfig::FIELD_NAMES,
        "odometry" => crate::odometry::OdometryConfig::FIELD_NAMES,
        "prediction" => crate::matching::motion::PredictionConfig::FIELD_NAMES,
        "mapping" => MappingConfig::FIELD_NAMES,
        "texture" => crate::maps::texture::TextureConfig::FIELD_NAMES,
        "texture.calibration" => crate::maps::texture::KinectCalibration::FIELD_NAMES,
        "kitti" => KittiConfig::FIELD_NAMES,
        "kitti.bev" => crate::maps::bev::BevParams::FIELD_NAMES,
        _ => return None,
    })
}

/// The keys of `[matching]` (or `[kitti.registration]`) and its sub-sections, by the rest of
/// the path after the section's name ("" = the section itself).
fn matching_fields_of(sub: &str) -> Option<&'static [&'static str]> {
    use crate::matching::params as p;
    Some(match sub {
        "" => ScanToMapParams::FIELD_NAMES,
        ".voxels" => p::VoxelParams::FIELD_NAMES,
        ".keyframes" => p::KeyframeParams::FIELD_NAMES,
        ".registration" => p::RegistrationParams::FIELD_NAMES,
        ".gate" => p::GateParams::FIELD_NAMES,
        ".plausibility" => p::PlausibilityParams::FIELD_NAMES,
        ".retry" => p::RetryParams::FIELD_NAMES,
        ".icp" => IcpParams::FIELD_NAMES,
        ".correlative" => crate::matching::correlative::CorrelativeParams::FIELD_NAMES,
        _ => return None,
    })
}

/// Where a key of the old flat `[matching]` / `[kitti.registration]` layout went, as
/// `[section.sub] key`; None for any other key or section.
fn moved_to(path: &str, key: &str) -> Option<String> {
    if path != "matching" && path != "kitti.registration" {
        return None;
    }
    crate::matching::params::MOVED_KEYS
        .iter()
        .find(|(old, _, _)| *old == key)
        .map(|(_, sub, new)| format!("[{path}.{sub}] {new}"))
}

/// Refuses a key that no section at its place has, naming the section, the key's line and
/// where the key moved (a key of an older layout) or else the closest valid key (serde's own
/// message lists every field and no section).
fn check_keys(text: &str, table: &toml::Table, path: &str) -> std::result::Result<(), String> {
    // A table where a value belongs is a type error, reported by deserialisation.
    let Some(known) = fields_of(path) else {
        return Ok(());
    };
    for (key, value) in table {
        if !known.contains(&key.as_str()) {
            let place = match path {
                "" => "top level".to_string(),
                p => format!("[{p}]"),
            };
            let line = key_line(text, key).map_or(String::new(), |n| format!("line {n}: "));
            if let Some(new_place) = moved_to(path, key) {
                return Err(format!(
                    "{line}unknown key {key:?} in {place}: it moved to {new_place}"
                ));
            }
            return Err(format!(
                "{line}unknown key {key:?} in {place} (did you mean {:?}?)",
                closest(key, known)
            ));
        }
        if let toml::Value::Table(sub) = value {
            let sub_path = match path {
                "" => key.clone(),
                p => format!("{p}.{key}"),
            };
            check_keys(text, sub, &sub_path)?;
        }
    }
    Ok(())
}

/// The first line (1-based) that sets `key` or opens a table ending in it.
fn key_line(text: &str, key: &str) -> Option<usize> {
    text.lines()
        .position(|line| {
            let line = line.trim().trim_start_matches('[').trim_end_matches(']');
            let name = line.split('=').next().unwrap_or("").trim();
            name == key || name.ends_with(&format!(".{key}"))
        })
        .map(|i| i + 1)
}

/// The candidate nearest to `key` by edit distance (ties: the first).
fn closest<'a>(key: &str, candidates: &[&'a str]) -> &'a str {
    candidates
        .iter()
        .min_by_key(|c| edit_distance(key, c))
        .copied()
        .unwrap_or("")
}

/// Levenshtein distance over characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut previous: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut current = vec![i + 1];
        for (j, cb) in b.iter().enumerate() {
            let substitute = previous[j] + usize::from(ca != *cb);
            current.push(substitute.min(previous[j + 1] + 1).min(current[j] + 1));
        }
        previous = current;
    }
    previous[b.len()]
}

/// A TOML error as one line: `line N ([section] key): message`.
fn located(text: &str, e: &toml::de::Error) -> String {
    let Some(span) = e.span() else {
        return e.message().to_string();
    };
    let start = span.start.min(text.len());
    let line_no = text[..start].matches('\n').count() + 1;
    let line = text.lines().nth(line_no - 1).unwrap_or("");
    let section = text
        .lines()
        .take(line_no)
        .filter_map(|l| l.trim().strip_prefix('['))
        .filter_map(|l| l.split(']').next())
        .last()
        .map(|s| s.trim_matches('[').trim().to_string());
    let key = line
        .split_once('=')
        .map(|(k, _)| k.trim())
        .filter(|k| !k.is_empty() && !k.starts_with('['));
    let place = match (section, key) {
        (Some(s), Some(k)) => format!(" ([{s}] {k})"),
        (None, Some(k)) => format!(" ({k})"),
        _ => String::new(),
    };
    // toml's messages may span lines ("invalid string\nexpected ..."): keep one.
    let message: Vec<&str> = e.message().split_whitespace().collect();
    format!("line {line_no}{place}: {}", message.join(" "))
}

/// Recursively replaces the values of `base` with those of `overrides`.
fn merge_tables(base: &mut toml::Table, overrides: toml::Table) {
    for (key, value) in overrides {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// Appends `[name]` and each scalar field of `value` with its doc comment. Nested tables are
/// skipped here: the caller emits them as their own sections, with their own docs.
fn section<T: Serialize + DocumentedFields>(out: &mut String, name: &str, value: &T) {
    let table = toml::Table::try_from(value).expect("config sections serialise to TOML tables");
    writeln!(out, "\n[{name}]").ok();
    for field in T::FIELD_NAMES {
        let value = table.get(*field);
        if value.is_some_and(|v| v.is_table()) {
            continue;
        }
        if let Ok(doc) = T::get_field_docs(field) {
            for line in doc.lines() {
                writeln!(out, "# {}", line.trim()).ok();
            }
        }
        match value {
            Some(v) => writeln!(out, "{field} = {v}").ok(),
            // An optional value that is unset by default: show the key, commented out.
            None => writeln!(out, "# {field} = (unset)").ok(),
        };
    }
}

/// `gridslam config`: prints the documented defaults.
pub fn run_config() -> Result<()> {
    print!("{}", Config::default().documented_toml());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn printed_defaults_parse_back_to_the_defaults() {
        let text = Config::default().documented_toml();
        let back: Config = toml::from_str(&text).unwrap();
        assert_eq!(back, Config::default());
        assert!(text.contains("# Cell size (m).\nresolution_m = 0.05"));
    }

    #[test]
    fn a_subset_overrides_only_itself() {
        let c: Config = toml::from_str("[mapping]\nresolution_m = 0.1\n").unwrap();
        assert_eq!(c.mapping.resolution_m, 0.1);
        assert_eq!(c.matching, ScanToMapParams::default());
    }

    #[test]
    fn unknown_keys_name_the_section_and_the_closest_key() {
        let e = Config::from_toml_str("[mapping]\nresolutoin_m = 0.1\n").unwrap_err();
        assert_eq!(
            e,
            "line 2: unknown key \"resolutoin_m\" in [mapping] (did you mean \"resolution_m\"?)"
        );
        let e =
            Config::from_toml_str("[kitti.loop_closure.gate]\nmax_corection_m = 1\n").unwrap_err();
        assert!(e.contains("[kitti.loop_closure.gate]") && e.contains("\"max_correction_m\""));
        let e = Config::from_toml_str("[maping]\n").unwrap_err();
        assert!(e.contains("top level") && e.contains("\"mapping\""), "{e}");
    }

    #[test]
    fn keys_of_the_flat_matching_layout_say_where_they_moved() {
        let e = Config::from_toml_str("[matching]\nmap_voxel_m = 0.05\n").unwrap_err();
        assert_eq!(
            e,
            "line 2: unknown key \"map_voxel_m\" in [matching]: it moved to [matching.voxels] \
             map_voxel_m"
        );
        let e = Config::from_toml_str("[kitti.registration]\n\nretry_yaw_steps = 2\n").unwrap_err();
        assert_eq!(
            e,
            "line 3: unknown key \"retry_yaw_steps\" in [kitti.registration]: it moved to \
             [kitti.registration.retry] yaw_steps"
        );
        // Elsewhere the same name is only a typo.
        let e = Config::from_toml_str("[mapping]\nmap_voxel_m = 0.05\n").unwrap_err();
        assert!(e.contains("did you mean"), "{e}");
        // The moved keys load in their new place.
        let c = Config::from_toml_str("[matching.keyframes]\ntranslation_m = 0.2\n").unwrap();
        assert_eq!(c.matching.keyframes.translation_m, 0.2);
    }

    #[test]
    fn type_and_syntax_errors_name_the_line_and_key() {
        let e = Config::from_toml_str("[loop_closure]\n\nenabled = \"yes\"\n").unwrap_err();
        assert!(
            e.starts_with("line 3 ([loop_closure] enabled): invalid type"),
            "{e}"
        );
        let e = Config::from_toml_str("[mapping]\nresolution_m = = 0.1\n").unwrap_err();
        assert!(e.starts_with("line 2"), "{e}");
        assert!(!e.contains('\n'), "{e}");
    }

    #[test]
    fn values_are_range_checked_when_loaded() {
        for (text, needle) in [
            (
                "[matching.voxels]\nmap_voxel_m = 0\n",
                "[matching.voxels] map_voxel_m = 0: must be",
            ),
            (
                "[matching.voxels]\nmap_voxel_m = -1\n",
                "[matching.voxels] map_voxel_m = -1: must be",
            ),
            (
                "[matching.voxels]\nscan_voxel_m = 0\n",
                "[matching.voxels] scan_voxel_m = 0: must be",
            ),
            (
                "[matching.voxels]\nscan_voxel_m = nan\n",
                "[matching.voxels] scan_voxel_m = NaN: must be",
            ),
            (
                "[kitti.registration.gate]\nmax_range_m = 0\n",
                "[kitti.registration.gate] max_range_m = 0: must be",
            ),
            (
                "[texture]\nframe_stride = 0\n",
                "[texture] frame_stride = 0: must be",
            ),
        ] {
            let e = Config::from_toml_str(text).unwrap_err();
            assert!(e.starts_with(needle), "{text}: {e}");
        }
    }

    #[test]
    fn the_defaults_are_valid() {
        assert_eq!(Config::default().validate(), Ok(()));
        assert_eq!(Config::from_toml_str(""), Ok(Config::default()));
    }

    #[test]
    fn every_printed_section_has_its_keys_known() {
        let text = Config::default().documented_toml();
        for line in text.lines().filter(|l| l.starts_with('[')) {
            let path = line.trim_matches(|c| c == '[' || c == ']');
            assert!(fields_of(path).is_some(), "{path}");
        }
        let top = toml::Table::try_from(Config::default()).unwrap();
        assert_eq!(top.len(), SECTIONS.len());
        assert!(top.keys().all(|k| SECTIONS.contains(&k.as_str())));
    }

    #[test]
    fn kitti_sections_keep_kitti_defaults() {
        let c = Config::from_toml_str("[kitti.registration.voxels]\nmap_voxel_m = 2.0\n").unwrap();
        assert_eq!(c.kitti.registration.voxels.map_voxel_m, 2.0);
        assert_eq!(
            c.kitti.registration.voxels.scan_voxel_m,
            KittiConfig::default().registration.voxels.scan_voxel_m
        );
        let kitti = KittiConfig::default();
        assert_eq!(c.kitti.registration.icp, kitti.registration.icp);
        assert_eq!(c.kitti.loop_closure, kitti.loop_closure);
        assert_ne!(c.kitti.loop_closure, LoopClosureConfig::default());
        assert!(
            Config::default()
                .documented_toml()
                .contains("[kitti.loop_closure.gate]")
        );
    }
}
