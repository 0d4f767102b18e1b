//! The one typed configuration of gridslam. Every stage owns its parameter struct (with
//! documented defaults); this file only gathers them. `gridslam config` prints the defaults as
//! commented TOML, and `--config FILE` overrides any subset of them.

use crate::error::{Error, Result, WithPath};
use crate::maps::MappingConfig;
use crate::matching::{IcpParams, ScanToMapParams};
use documented::DocumentedFields;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

/// All parameters of `gridslam run`, one section per stage.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub dataset: crate::dataset::DatasetConfig,
    pub odometry: crate::odometry::OdometryConfig,
    pub matching: ScanToMapParams,
    pub prediction: crate::matching::motion::PredictionConfig,
    pub loop_closure: crate::pipeline::loop_closing::LoopClosureConfig,
    pub mapping: MappingConfig,
    pub texture: crate::maps::texture::TextureConfig,
}

impl Config {
    /// The defaults, overridden by `path` when given.
    pub fn load(path: Option<&Path>) -> Result<Self> {
        let Some(path) = path else {
            return Ok(Self::default());
        };
        let text = std::fs::read_to_string(path).with_path(path)?;
        Self::from_toml_str(path, &text)
    }

    /// The defaults overridden by the TOML `text` (`path` only names the file in errors).
    pub fn from_toml_str(path: &Path, text: &str) -> Result<Self> {
        toml::from_str(text).map_err(|e| Error::file(path, e.message()))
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
        section(&mut out, "prediction", &self.prediction);
        section(&mut out, "loop_closure", &self.loop_closure);
        section(
            &mut out,
            "loop_closure.candidates",
            &self.loop_closure.candidates,
        );
        section(
            &mut out,
            "loop_closure.optimizer",
            &self.loop_closure.optimizer,
        );
        section(&mut out, "mapping", &self.mapping);
        section(&mut out, "texture", &self.texture);
        section(&mut out, "texture.calibration", &self.texture.calibration);
        out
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
        assert!(toml::from_str::<Config>("[mapping]\nresolutoin_m = 0.1\n").is_err());
    }
}
