//! ROS bags as 2D datasets, without ROS: a ROS 2 bag (a folder with `metadata.yaml` and `.mcap`
//! or `.db3` storage, CDR messages; or one such file) and a ROS 1 `.bag` (v2.0; uncompressed,
//! bz2 or lz4 chunks).
//!
//! Read: `sensor_msgs/LaserScan` (the scans; REP 117: `inf`, `NaN` and readings outside
//! `[range_min, range_max]` are no-returns, the angle fields define the beams),
//! `nav_msgs/Odometry` (the odometry) or, without an odometry topic, the `odom → base`
//! transforms on `/tf`, and `/tf_static` (the laser's pose on the robot). Everything else is
//! skipped. Scans keep the bag's order and their header stamps (the stamps of every output).

mod messages;
mod ros1;
mod ros2;

pub use messages::{
    LaserScan, Odometry, Transform, Wire, decode_laser_scan, decode_odometry, decode_tf_message,
};

use crate::dataset::{Dataset2d, DatasetConfig, DatasetFormat, OdometrySource, Scan2d};
use crate::error::{Error, Result};
use crate::geometry::{Rigid2, Rigid3};
use std::collections::BTreeMap;
use std::path::Path;

/// Which topics to read; `None` = the only candidate in the bag.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RosbagOptions {
    /// A `sensor_msgs/LaserScan` topic.
    pub scan_topic: Option<String>,
    /// A `nav_msgs/Odometry` topic.
    pub odom_topic: Option<String>,
}

const LASER_SCAN: &str = "sensor_msgs/LaserScan";
const ODOMETRY: &str = "nav_msgs/Odometry";
const TF_MESSAGE: &str = "tf2_msgs/TFMessage";

/// The storage kinds, told apart by their first bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Storage {
    Ros1,
    Mcap,
    Sqlite,
}

fn storage_of_bytes(head: &[u8]) -> Option<Storage> {
    if head.starts_with(b"#ROSBAG V2.0\n") {
        Some(Storage::Ros1)
    } else if head.starts_with(b"\x89MCAP0\r\n") {
        Some(Storage::Mcap)
    } else if head.starts_with(b"SQLite format 3\0") {
        Some(Storage::Sqlite)
    } else {
        None
    }
}

fn file_head(path: &Path) -> Vec<u8> {
    use std::io::Read;
    let mut head = Vec::with_capacity(16);
    if let Ok(f) = std::fs::File::open(path) {
        f.take(16).read_to_end(&mut head).ok();
    }
    head
}

/// Is `path` a ROS bag: a folder with `metadata.yaml`, or a file named `*.bag`, `*.mcap` or
/// `*.db3`, or any file starting like one?
pub fn is_rosbag(path: &Path) -> bool {
    if path.is_dir() {
        return path.join("metadata.yaml").is_file();
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    matches!(ext.as_str(), "bag" | "mcap" | "db3") || storage_of_bytes(&file_head(path)).is_some()
}

/// What one pass over a bag collected, per topic (sorted by name, so choices and error
/// messages do not depend on the storage's order).
#[derive(Default)]
struct Collected {
    /// Topic → message type (normalised to ROS 1 style, `pkg/Type`).
    types: BTreeMap<String, String>,
    scans: BTreeMap<String, Vec<LaserScan>>,
    odometry: BTreeMap<String, Vec<Odometry>>,
    /// `/tf` and `/tf_static`.
    tf: Vec<Transform>,
    tf_static: Vec<Transform>,
    /// Messages seen per topic (for error messages).
    counts: BTreeMap<String, usize>,
}

impl Collected {
    /// Takes one message; decodes it when its type is one of the three used.
    fn message(
        &mut self,
        topic: &str,
        msg_type: &str,
        wire: Wire,
        data: &[u8],
    ) -> std::result::Result<(), String> {
        let msg_type = msg_type.replace("/msg/", "/");
        let n = self.counts.entry(topic.to_string()).or_default();
        *n += 1;
        let context = |e: String| format!("{topic} message {n}: {e}");
        match msg_type.as_str() {
            LASER_SCAN => {
                let scan = messages::decode_laser_scan(data, wire).map_err(context)?;
                self.scans.entry(topic.to_string()).or_default().push(scan);
            }
            ODOMETRY => {
                let odom = messages::decode_odometry(data, wire).map_err(context)?;
                self.odometry
                    .entry(topic.to_string())
                    .or_default()
                    .push(odom);
            }
            TF_MESSAGE if topic == "/tf" || topic == "/tf_static" => {
                let transforms = messages::decode_tf_message(data, wire).map_err(context)?;
                match topic {
                    "/tf" => self.tf.extend(transforms),
                    _ => self.tf_static.extend(transforms),
                }
            }
            _ => {}
        }
        self.types.entry(topic.to_string()).or_insert(msg_type);
        Ok(())
    }

    fn topics_of(&self, msg_type: &str) -> Vec<&str> {
        self.types
            .iter()
            .filter(|(_, t)| t.as_str() == msg_type)
            .map(|(n, _)| n.as_str())
            .collect()
    }
}

/// Reads every message of the bag at `path` into [`Collected`].
fn collect(path: &Path) -> Result<Collected> {
    let mut collected = Collected::default();
    if path.is_dir() {
        ros2::read_bag_folder(path, &mut collected)?;
        return Ok(collected);
    }
    match storage_of_bytes(&file_head(path)) {
        Some(Storage::Ros1) => ros1::read_bag(path, &mut collected)?,
        Some(Storage::Mcap) => ros2::read_mcap(path, &mut collected)?,
        Some(Storage::Sqlite) => ros2::read_sqlite(path, &mut collected)?,
        None => {
            let what = if std::fs::metadata(path).is_ok_and(|m| m.len() == 0) {
                "an empty file"
            } else {
                "an unknown file"
            };
            return Err(Error::file(
                path,
                format!(
                    "not a ROS bag: {what}, expected a ROS 1 bag (#ROSBAG V2.0), an MCAP file, a \
                     ROS 2 SQLite file or a bag folder with metadata.yaml"
                ),
            ));
        }
    }
    Ok(collected)
}

/// Picks the topic of `msg_type`: `wanted` when given (it must have that type), else the only
/// one. The errors list the candidates.
fn choose_topic<'a>(
    path: &Path,
    collected: &'a Collected,
    msg_type: &str,
    wanted: Option<&'a str>,
    flag: &str,
) -> Result<Option<&'a str>> {
    let candidates = collected.topics_of(msg_type);
    let listed = if candidates.is_empty() {
        "none".to_string()
    } else {
        candidates.join(", ")
    };
    match wanted {
        Some(topic) if candidates.contains(&topic) => Ok(Some(topic)),
        Some(topic) => Err(Error::file(
            path,
            format!(
                "{flag} {topic}: no {msg_type} topic of that name (the bag's {msg_type} topics: \
                 {listed})"
            ),
        )),
        None => match candidates[..] {
            [] => Ok(None),
            [one] => Ok(Some(one)),
            _ => Err(Error::file(
                path,
                format!("several {msg_type} topics ({listed}): choose one with {flag}"),
            )),
        },
    }
}

/// Loads a ROS bag (see the module docs) as a 2D dataset.
pub fn load_rosbag(
    path: &Path,
    options: &RosbagOptions,
    _config: &DatasetConfig,
) -> Result<Dataset2d> {
    if !path.exists() {
        return Err(Error::file(path, "no such file or folder"));
    }
    let collected = collect(path)?;
    dataset_from(path, &collected, options)
}

/// [`load_rosbag`] on one storage file already in memory (a ROS 1 bag, an MCAP or a ROS 2
/// SQLite file, told apart by their first bytes); `path` only names it in errors. Compressed
/// chunks decompress to at most `limit` bytes in all (see [`crate::base::limits`]).
pub fn load_rosbag_bytes(
    path: &Path,
    bytes: &[u8],
    options: &RosbagOptions,
    limit: u64,
) -> Result<Dataset2d> {
    let mut collected = Collected::default();
    let read = match storage_of_bytes(bytes) {
        Some(Storage::Ros1) => ros1::read_bytes(bytes, &mut collected, limit),
        Some(Storage::Mcap) => ros2::read_mcap_bytes(bytes, &mut collected, limit),
        Some(Storage::Sqlite) => ros2::read_sqlite_bytes(bytes, &mut collected),
        None => Err(
            "not a ROS bag: expected a ROS 1 bag (#ROSBAG V2.0), an MCAP file or a \
                     ROS 2 SQLite file"
                .to_string(),
        ),
    };
    read.map_err(|e| Error::file(path, e))?;
    dataset_from(path, &collected, options)
}

/// The 2D dataset of what [`collect`] read: the chosen topics, the odometry, the laser pose.
fn dataset_from(path: &Path, collected: &Collected, options: &RosbagOptions) -> Result<Dataset2d> {
    let all_topics = || {
        let list: Vec<String> = collected
            .types
            .iter()
            .map(|(n, t)| format!("{n} ({t})"))
            .collect();
        if list.is_empty() {
            "none".to_string()
        } else {
            list.join(", ")
        }
    };
    let Some(scan_topic) = choose_topic(
        path,
        collected,
        LASER_SCAN,
        options.scan_topic.as_deref(),
        "--scan-topic",
    )?
    else {
        return Err(Error::file(
            path,
            format!("no {LASER_SCAN} topic (the bag's topics: {})", all_topics()),
        ));
    };
    let scans = &collected.scans[scan_topic];
    if scans.is_empty() {
        return Err(Error::file(path, format!("{scan_topic} has no messages")));
    }
    let laser_frame = scans[0].frame_id.as_str();
    let odom_topic = choose_topic(
        path,
        collected,
        ODOMETRY,
        options.odom_topic.as_deref(),
        "--odom-topic",
    )?;
    let odometry = match odom_topic {
        Some(topic) => odometry_from_topic(path, topic, &collected.odometry[topic])?,
        None => odometry_from_tf(collected, laser_frame)
            .map_err(|e| Error::file(path, format!("{e} (the bag's topics: {})", all_topics())))?,
    };
    let (t_base_laser, laser_why) =
        laser_on_robot(&collected.tf_static, &odometry.base_frame, laser_frame);
    let t_robot_lidar = t_base_laser.to_rigid2();

    let mut scan_times_s: Vec<f64> = scans.iter().map(|s| s.stamp_s).collect();
    let mut odom_times_s = odometry.time_s.clone();
    let repaired = repair_stamps(&mut scan_times_s, &mut odom_times_s);
    check_order(path, scan_topic, &scan_times_s)?;
    check_order(path, &odometry.source, &odom_times_s)?;

    let no_returns: usize = scans
        .iter()
        .map(|s| s.ranges_m.iter().filter(|r| !is_return(s, **r)).count())
        .sum();
    let notes = vec![
        format!(
            "{} scans on {scan_topic} (frame {laser_frame}), {} odometry poses from {}",
            scans.len(),
            odometry.poses.len(),
            odometry.source
        ),
        format!(
            "{no_returns} readings are no-returns (inf, NaN or outside [range_min, range_max])"
        ),
        format!("{repaired} time stamps repaired"),
        format!(
            "laser at {:?} (x m, y m, yaw rad) on the robot ({laser_why})",
            t_robot_lidar.to_xy_yaw()
        ),
    ];
    let scans = scans
        .iter()
        .zip(&scan_times_s)
        .map(|(s, &time_s)| to_scan2d(s, time_s))
        .collect();
    Ok(Dataset2d {
        name: bag_name(path),
        format: DatasetFormat::Rosbag,
        path: path.to_path_buf(),
        scans,
        odometry: OdometrySource::Poses {
            time_s: odom_times_s,
            poses: odometry.poses,
        },
        t_robot_lidar,
        kinect: None,
        notes,
    })
}

/// The folder name of a ROS 2 bag, the file stem otherwise (`intel_ros1`).
fn bag_name(path: &Path) -> String {
    let name = if path.is_dir() {
        path.file_name()
    } else {
        path.file_stem()
    };
    name.and_then(|n| n.to_str())
        .unwrap_or("rosbag")
        .to_string()
}

/// REP 117: a reading is a return when finite and within `[range_min, range_max]`.
fn is_return(scan: &LaserScan, r: f32) -> bool {
    r.is_finite() && r >= scan.range_min_m && r <= scan.range_max_m
}

fn to_scan2d(s: &LaserScan, time_s: f64) -> Scan2d {
    // Scan2d drops readings at or beyond range_max_m; REP 117 keeps range_max itself, so the
    // limit is the next double above it. A missing or nonsensical range_max means none.
    let range_max_m = f64::from(s.range_max_m);
    let range_max_m = if range_max_m.is_finite() && range_max_m > 0.0 {
        range_max_m.next_up()
    } else {
        f64::INFINITY
    };
    let (angle_min_rad, angle_increment_rad) = beam_angles_rad(s);
    Scan2d {
        time_s,
        logged_time_s: s.stamp_s,
        angle_min_rad,
        angle_increment_rad,
        range_min_m: f64::from(s.range_min_m).max(0.0),
        range_max_m,
        // Out-of-range readings become +inf so Scan2d counts them as no-returns.
        ranges_m: s
            .ranges_m
            .iter()
            .map(|&r| {
                if r.is_nan() || is_return(s, r) {
                    r
                } else {
                    f32::INFINITY
                }
            })
            .collect(),
    }
}

/// The beam angles in double precision. The message has float32 angles, roundings of what
/// the driver computed; an increment that is exactly the float32 of π/k for a whole k (1°,
/// 0.5°, 0.25°, 360/1024°, ...) is taken as π/k, and a start angle that is then exactly a whole
/// number of increments (−90°, −135°, ...) as that multiple. Otherwise the float32 values stand.
/// Why: the float32 rounding (up to 3e-8 rad per beam, a few µm at 50 m) is enough to send the
/// scan matching on another path than a run on the same scans in double precision (CARMEN).
fn beam_angles_rad(s: &LaserScan) -> (f64, f64) {
    let (min32, inc32) = (s.angle_min_rad, s.angle_increment_rad);
    let pi = std::f64::consts::PI;
    let k = (pi / f64::from(inc32)).round();
    if !(k.is_finite() && k >= 1.0 && (pi / k) as f32 == inc32) {
        return (f64::from(min32), f64::from(inc32));
    }
    let increment = pi / k;
    let m = (f64::from(min32) / increment).round();
    let start = if (m * increment) as f32 == min32 {
        m * increment
    } else {
        f64::from(min32)
    };
    (start, increment)
}

/// Odometry poses and where they came from.
#[derive(Debug)]
struct BagOdometry {
    time_s: Vec<f64>,
    poses: Vec<Rigid2>,
    /// The robot frame the poses are of (`base_link`).
    base_frame: String,
    /// For notes and errors: `/odom` or `/tf odom → base_link`.
    source: String,
}

fn odometry_from_topic(path: &Path, topic: &str, msgs: &[Odometry]) -> Result<BagOdometry> {
    let Some(first) = msgs.first() else {
        return Err(Error::file(path, format!("{topic} has no messages")));
    };
    Ok(BagOdometry {
        time_s: msgs.iter().map(|m| m.stamp_s).collect(),
        poses: msgs.iter().map(|m| m.pose.to_rigid2()).collect(),
        base_frame: first.child_frame_id.clone(),
        source: topic.to_string(),
    })
}

/// The static frame tree: child → (parent, T_parent_child).
fn static_parents(tf_static: &[Transform]) -> BTreeMap<&str, (&str, Rigid3)> {
    tf_static
        .iter()
        .map(|t| {
            (
                t.child_frame_id.as_str(),
                (t.frame_id.as_str(), t.t_frame_child),
            )
        })
        .collect()
}

/// The laser frame and its static ancestors, nearest first, each with `T_frame_laser`.
fn static_chain<'a>(tf_static: &'a [Transform], laser_frame: &'a str) -> Vec<(&'a str, Rigid3)> {
    let parents = static_parents(tf_static);
    let mut chain = vec![(laser_frame, Rigid3::identity())];
    while let Some(&(parent, t_parent_child)) = parents.get(chain[chain.len() - 1].0) {
        // A cycle in a corrupt tree must not loop forever.
        if chain.iter().any(|(f, _)| *f == parent) {
            break;
        }
        let t_parent_laser = t_parent_child.compose(&chain[chain.len() - 1].1);
        chain.push((parent, t_parent_laser));
    }
    chain
}

/// `T_base_laser` from the static transforms, and how it was found.
fn laser_on_robot(
    tf_static: &[Transform],
    base_frame: &str,
    laser_frame: &str,
) -> (Rigid3, String) {
    match static_chain(tf_static, laser_frame)
        .into_iter()
        .find(|(f, _)| *f == base_frame)
    {
        Some((_, t)) if base_frame == laser_frame => (t, "the scans are in the robot frame".into()),
        Some((_, t)) => (t, format!("/tf_static {base_frame} → {laser_frame}")),
        None => (
            Rigid3::identity(),
            format!(
                "no /tf_static chain {base_frame} → {laser_frame}: assumed at the robot centre"
            ),
        ),
    }
}

/// Odometry from the dynamic `/tf` transforms whose child is the laser frame or one of its
/// static ancestors (the nearest such frame is the robot frame, its parent the odometry
/// frame).
fn odometry_from_tf(
    collected: &Collected,
    laser_frame: &str,
) -> std::result::Result<BagOdometry, String> {
    let chain = static_chain(&collected.tf_static, laser_frame);
    let Some((base, parent)) = chain.iter().find_map(|(frame, _)| {
        collected
            .tf
            .iter()
            .find(|t| t.child_frame_id == *frame)
            .map(|t| (*frame, t.frame_id.as_str()))
    }) else {
        let frames: Vec<&str> = chain.iter().map(|(f, _)| *f).collect();
        return Err(format!(
            "no odometry: no {ODOMETRY} topic and no /tf transform to the laser's frames ({})",
            frames.join(" → ")
        ));
    };
    let transforms: Vec<&Transform> = collected
        .tf
        .iter()
        .filter(|t| t.child_frame_id == base && t.frame_id == parent)
        .collect();
    Ok(BagOdometry {
        time_s: transforms.iter().map(|t| t.stamp_s).collect(),
        poses: transforms
            .iter()
            .map(|t| t.t_frame_child.to_rigid2())
            .collect(),
        base_frame: base.to_string(),
        source: format!("/tf {parent} → {base}"),
    })
}

/// Bags written from CARMEN logs inherit their clock glitches; the CARMEN repair (leading
/// zeros dropped from the microseconds, isolated outliers) is applied to the stamps as
/// microsecond text, which the nanosecond stamps reproduce exactly. On a bag with monotone
/// stamps it changes nothing. Returns how many stamps changed.
fn repair_stamps(scan_times_s: &mut [f64], odom_times_s: &mut [f64]) -> usize {
    use crate::dataset::carmen::{has_leading_zero_glitch, repair_time_stamps};
    let monotone = |t: &[f64]| t.windows(2).all(|w| w[0] <= w[1]);
    if monotone(scan_times_s) && monotone(odom_times_s) {
        return 0;
    }
    let glitch = has_leading_zero_glitch(&[&*scan_times_s, &*odom_times_s]);
    let mut repaired = 0;
    for times in [scan_times_s, odom_times_s] {
        let texts: Vec<String> = times.iter().map(|t| format!("{t:.6}")).collect();
        let texts: Vec<&str> = texts.iter().map(String::as_str).collect();
        repaired += repair_time_stamps(times, &texts, glitch);
    }
    repaired
}

fn check_order(path: &Path, topic: &str, times_s: &[f64]) -> Result<()> {
    match times_s.windows(2).position(|w| w[1] < w[0]) {
        None => Ok(()),
        Some(i) => Err(Error::file(
            path,
            format!(
                "{topic} message {}: stamp {:.6} goes backwards (previous {:.6})",
                i + 2,
                times_s[i + 1],
                times_s[i]
            ),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(ranges_m: Vec<f32>) -> LaserScan {
        LaserScan {
            stamp_s: 1.0,
            frame_id: "laser".into(),
            angle_min_rad: -1.0,
            angle_max_rad: 1.0,
            angle_increment_rad: 0.5,
            range_min_m: 0.1,
            range_max_m: 10.0,
            ranges_m,
        }
    }

    #[test]
    fn rep117_out_of_range_readings_are_no_returns() {
        let s = to_scan2d(
            &scan(vec![0.05, 1.0, 10.0, 10.5, f32::INFINITY, f32::NAN]),
            1.0,
        );
        let pts = s.points_robot(&Rigid2::identity());
        // 1.0 and exactly range_max are returns; 0.05, 10.5 and inf are no-returns.
        assert_eq!(pts.beams, vec![1, 2]);
        assert_eq!((pts.n_max_range, pts.n_invalid), (3, 1));
        assert_eq!(s.beam_angle_rad(2), 0.0);
    }

    #[test]
    fn float32_beam_angles_are_recovered_in_double_precision() {
        let pi = std::f64::consts::PI;
        let mut s = scan(vec![1.0; 180]);
        s.angle_min_rad = (-pi / 2.0) as f32;
        s.angle_increment_rad = (pi / 180.0) as f32;
        let (start, step) = beam_angles_rad(&s);
        assert_eq!(step, pi / 180.0);
        assert!((start + pi / 2.0).abs() < 1e-15, "{start}");
        // Hokuyo UTM-30LX: 0.25° steps from -135°.
        s.angle_min_rad = (-0.75 * pi) as f32;
        s.angle_increment_rad = (pi / 720.0) as f32;
        assert_eq!(beam_angles_rad(&s), (-540.0 * (pi / 720.0), pi / 720.0));
        // Not a whole fraction of π: the float32 values stand.
        s.angle_increment_rad = 0.0043;
        s.angle_min_rad = -2.0862138;
        assert_eq!(
            beam_angles_rad(&s),
            (f64::from(-2.0862138f32), f64::from(0.0043f32))
        );
    }

    fn tf(parent: &str, child: &str, x: f64) -> Transform {
        Transform {
            stamp_s: 0.0,
            frame_id: parent.into(),
            child_frame_id: child.into(),
            t_frame_child: Rigid3::from_translation_quaternion([x, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
        }
    }

    #[test]
    fn laser_pose_composes_the_static_chain() {
        let statics = [tf("base_link", "mount", 0.2), tf("mount", "laser", 0.05)];
        let (t, why) = laser_on_robot(&statics, "base_link", "laser");
        assert!((t.translation.x - 0.25).abs() < 1e-12, "{why}");
        let (t, why) = laser_on_robot(&statics, "base_footprint", "laser");
        assert_eq!(t.translation.x, 0.0);
        assert!(why.contains("assumed"), "{why}");
        // A cycle ends the walk.
        let cyclic = [tf("a", "laser", 1.0), tf("laser", "a", 1.0)];
        assert_eq!(static_chain(&cyclic, "laser").len(), 2);
    }

    #[test]
    fn odometry_from_tf_finds_the_robot_frame() {
        let mut c = Collected {
            tf_static: vec![tf("base_link", "laser", 0.1)],
            ..Collected::default()
        };
        c.tf = vec![
            tf("odom", "base_link", 1.0),
            tf("map", "odom", 5.0),
            tf("odom", "base_link", 2.0),
        ];
        let o = odometry_from_tf(&c, "laser").unwrap();
        assert_eq!(o.base_frame, "base_link");
        assert_eq!(o.source, "/tf odom → base_link");
        assert_eq!(o.poses.len(), 2);
        assert_eq!(o.poses[1].x(), 2.0);
        c.tf.clear();
        let e = odometry_from_tf(&c, "laser").unwrap_err();
        assert!(e.contains("laser → base_link"), "{e}");
    }
}
