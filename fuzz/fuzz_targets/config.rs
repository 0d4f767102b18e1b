//! The TOML configuration: `config::Config::from_toml_str`; a configuration that loads must
//! print (`documented_toml`) and load again.
#![no_main]
use gridslam::config::Config;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(config) = Config::from_toml_str(text) {
        let printed = config.documented_toml();
        Config::from_toml_str(&printed).expect("printed configuration loads again");
    }
});
