//! The one typed configuration of gridslam. Every stage owns its parameter struct (with
//! documented defaults); this file only gathers them, one section per concern, the KITTI mode
//! included. `gridslam config` prints the defaults as commented TOML, and `--config FILE`
//! (for `run` and `kitti` alike) overrides any subset of them.

use crate::error::{Error, Result, WithPath};
use crate::loop_closing::LoopClosureConfig;
use crate::maps::MappingConfig;
use crate::matching::{IcpParams, ScanToMapParams};
use crate::pipeline::kitti::KittiConfig;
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

    /// [`Config::load`] of the text of a file.
    pub fn from_toml_str(text: &str) -> std::result::Result<Self, String> {
        let overrides: toml::Table = toml::from_str(text).map_err(|e| e.message().to_string())?;
        let mut merged = toml::Table::try_from(Self::default())
            .map_err(|e| format!("the default configuration: {e}"))?;
        merge_tables(&mut merged, overrides);
        toml::Value::Table(merged)
            .try_into()
            .map_err(|e: toml::de::Error| e.message().to_string())
    }

    /// The configuration as TOML with each field's documentation as a comment.
    pub fn documented_toml(&self) -> String {
        let mut out = String::from(
            "# gridslam configuration: every value shown is the default.\n\
             # Pass a file with any subset of these to `gridslam run --config FILE`.\n",
        );
        section(&mut out, "dataset", &self.dataset);
        section(&mut out, "odometry", &self.odometry);
        section(&mut out, "matching", &self.matching);
        section::<IcpParams>(&mut out, "matching.icp", &self.matching.icp);
        section(&mut out, "matching.correlative", &self.matching.correlative);
        section(&mut out, "prediction", &self.prediction);
        loop_closure_sections(&mut out, "loop_closure", &self.loop_closure);
        section(&mut out, "mapping", &self.mapping);
        section(&mut out, "texture", &self.texture);
        section(&mut out, "texture.calibration", &self.texture.calibration);
        let kitti = &self.kitti;
        section(&mut out, "kitti", kitti);
        section(&mut out, "kitti.registration", &kitti.registration);
        section::<IcpParams>(&mut out, "kitti.registration.icp", &kitti.registration.icp);
        section(
            &mut out,
            "kitti.registration.correlative",
            &kitti.registration.correlative,
        );
        section(&mut out, "kitti.bev", &kitti.bev);
        loop_closure_sections(&mut out, "kitti.loop_closure", &kitti.loop_closure);
        out
    }
}

/// `[name]` and its sub-sections of a loop-closing configuration.
fn loop_closure_sections(out: &mut String, name: &str, config: &LoopClosureConfig) {
    section(out, name, config);
    section(out, &format!("{name}.keyframes"), &config.keyframes);
    section(out, &format!("{name}.candidates"), &config.candidates);
    section(out, &format!("{name}.verification"), &config.verification);
    section(out, &format!("{name}.gate"), &config.gate);
    section(out, &format!("{name}.edges"), &config.edges);
    section(out, &format!("{name}.optimizer"), &config.optimizer);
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
    fn unknown_keys_are_rejected() {
        assert!(Config::from_toml_str("[mapping]\nresolutoin_m = 0.1\n").is_err());
    }

    #[test]
    fn kitti_sections_keep_kitti_defaults() {
        let c = Config::from_toml_str("[kitti.registration]\nmap_voxel_m = 2.0\n").unwrap();
        assert_eq!(c.kitti.registration.map_voxel_m, 2.0);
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
