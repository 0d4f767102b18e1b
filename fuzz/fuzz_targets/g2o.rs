//! g2o pose graphs: `graph::g2o::parse_g2o_any` and both fixed-dimension parsers; a graph
//! that reads must also write (`format_g2o`) and read back.
#![no_main]
use gridslam::graph::g2o::{self, AnyG2o};
use gridslam::graph::{Se2, Se3};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    // `read_g2o_any` reads with `read_to_string`: non-UTF-8 is an I/O error before parsing.
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.g2o");
    if let Ok(any) = g2o::parse_g2o_any(path, text) {
        match any {
            AnyG2o::Se2(g) => {
                let out = g2o::format_g2o(&g.graph, Some(&g.ids)).expect("ids match poses");
                g2o::parse_g2o::<Se2>(path, &out).expect("a written SE(2) graph reads back");
            }
            AnyG2o::Se3(g) => {
                let out = g2o::format_g2o(&g.graph, Some(&g.ids)).expect("ids match poses");
                g2o::parse_g2o::<Se3>(path, &out).expect("a written SE(3) graph reads back");
            }
        }
    }
    let _ = g2o::parse_g2o::<Se2>(path, text);
    let _ = g2o::parse_g2o::<Se3>(path, text);
});
