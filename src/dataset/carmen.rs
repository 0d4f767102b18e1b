//! CARMEN `.clf` / `.log` files (`../shared/datasets/carmen/README.md`), plain, bzip2 or gzip
//! (chosen by magic bytes, so a misnamed file still reads).
//!
//! Parsed messages: `ODOM`, `FLASER`, `ROBOTLASER1`, `PARAM`. Known tags that carry nothing we
//! use (`RLASER`, `RAWLASER1..4`, `TRUEPOS`, `NEFF`, `SYNC`, `ROBOTLASER2`, GPS/NMEA, ...) and
//! unknown tags are skipped and counted; `#` lines are comments. Every message keeps its
//! `ipc_timestamp` exactly as logged (benchmark relations refer to it) and a repaired,
//! monotone `time_s` used for synchronisation (see [`repair_time_stamps`]).
//!
//! Speed: one pass over the decompressed text, `split_ascii_whitespace` and the standard
//! library's (Eisel–Lemire) float parser; no regex.

use crate::base::bzip2_blocks::{self, Decoded};
use crate::base::limits;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::io::Read;
use std::path::Path;

/// How FLASER beam angles are spaced (the format carries no angles: 180° centred on the
/// heading, first beam at −π/2, counter-clockwise).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlaserAngleStep {
    /// π/n when n is 180 or 360 (1° / 0.5°, INESC TEC's "assume 1.0 deg resolution"),
    /// else π/(n−1) (181 or 361 beams spanning −90°…+90° exactly).
    #[default]
    Auto,
    /// Always π/n.
    PiOverN,
    /// Always π/(n−1) (`linspace(-pi/2, pi/2, n)`, as acschaefer/ple's carmenread.m).
    #[serde(rename = "pi_over_n_minus_1")]
    PiOverNMinus1,
}

impl FlaserAngleStep {
    /// Beam spacing in radians for `n` beams.
    pub fn step_rad(self, n: usize) -> f64 {
        let pi = std::f64::consts::PI;
        let n_f = n as f64;
        match self {
            FlaserAngleStep::PiOverN => pi / n_f,
            FlaserAngleStep::PiOverNMinus1 if n > 1 => pi / (n_f - 1.0),
            FlaserAngleStep::PiOverNMinus1 => pi,
            FlaserAngleStep::Auto if n == 180 || n == 360 || n <= 1 => pi / n_f.max(1.0),
            FlaserAngleStep::Auto => pi / (n_f - 1.0),
        }
    }
}

/// A parsed `ODOM` line.
#[derive(Clone, Debug, PartialEq)]
pub struct OdomMessage {
    /// Robot centre pose in the odometry frame: x (m), y (m), θ (rad).
    pub pose: [f64; 3],
    /// Translational (m/s) and rotational (rad/s) velocity, acceleration (m/s²).
    pub tv: f64,
    pub rv: f64,
    pub accel: f64,
    /// As logged (sender clock, s).
    pub ipc_timestamp: f64,
    /// Monotone time (s): `ipc_timestamp` after [`repair_time_stamps`].
    pub time_s: f64,
    pub logger_timestamp: f64,
    /// 1-based line number in the decompressed log.
    pub line: usize,
}

/// Which message a laser scan came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LaserKind {
    Flaser,
    RobotLaser1,
}

/// A parsed `FLASER` or `ROBOTLASER1` line.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserMessage {
    pub kind: LaserKind,
    /// Metres, beam order (NaN/inf are kept: invalid readings, dropped later).
    pub ranges: Vec<f32>,
    /// ROBOTLASER1 only: start angle (rad), angular resolution (rad), max range (m).
    pub start_angle_rad: Option<f64>,
    pub angular_resolution_rad: Option<f64>,
    pub max_range_m: Option<f64>,
    /// Laser pose in the odometry frame (x, y, θ).
    pub laser_pose: [f64; 3],
    /// Robot (odometry) pose at the scan time (x, y, θ).
    pub robot_pose: [f64; 3],
    /// As logged.
    pub ipc_timestamp: f64,
    /// Monotone time (s), see [`repair_time_stamps`].
    pub time_s: f64,
    pub logger_timestamp: f64,
    pub line: usize,
}

/// A whole log.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CarmenLog {
    /// `PARAM name value`, in file order.
    pub params: Vec<(String, String)>,
    pub odom: Vec<OdomMessage>,
    pub flaser: Vec<LaserMessage>,
    pub robotlaser: Vec<LaserMessage>,
    /// Lines with known tags that are not used (`RLASER`, `TRUEPOS`, ...), skipped.
    pub skipped_lines: usize,
    /// Lines with unknown tags, skipped.
    pub unknown_lines: usize,
    /// Time stamps changed by [`repair_time_stamps`] (over all message types).
    pub repaired_time_stamps: usize,
}

impl CarmenLog {
    /// The value of `PARAM name`, last occurrence.
    pub fn param(&self, name: &str) -> Option<&str> {
        self.params
            .iter()
            .rev()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }

    /// Errors (naming the line) when the `ODOM` times go backwards after repair.
    pub fn check_odom_time_order(&self, path: &Path) -> Result<()> {
        check_monotone(path, "ODOM", self.odom.iter().map(|m| (m.time_s, m.line)))
    }

    /// Errors (naming the line) when the laser message times go backwards after repair.
    pub fn check_laser_time_order(&self, path: &Path, kind: LaserKind) -> Result<()> {
        let (tag, msgs) = match kind {
            LaserKind::Flaser => ("FLASER", &self.flaser),
            LaserKind::RobotLaser1 => ("ROBOTLASER1", &self.robotlaser),
        };
        check_monotone(path, tag, msgs.iter().map(|m| (m.time_s, m.line)))
    }

    /// A numeric PARAM; `Err` when present but not a finite number.
    pub fn param_f64(&self, path: &Path, name: &str) -> Result<Option<f64>> {
        match self.param(name) {
            None => Ok(None),
            Some(v) => match v.parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(Error::file(
                    path,
                    format!("PARAM {name} has a bad value \"{v}\""),
                )),
            },
        }
    }
}

pub use crate::base::decompress::read_decompressed;

/// Reads and parses a CARMEN log (see the module docs); `repair` enables
/// [`repair_time_stamps`]. Errors name the file and, for a bad line, its number. Time order is
/// not checked here (a stream the caller does not use may be disordered, e.g. the zeroed ODOM
/// lines of the "corrected" logs): call [`CarmenLog::check_laser_time_order`] /
/// [`CarmenLog::check_odom_time_order`] for the streams used.
pub fn read_log(path: &Path, repair: bool) -> Result<CarmenLog> {
    let raw = std::fs::read(path).map_err(|e| Error::file(path, e))?;
    parse_log_bytes(path, &raw, repair)
}

/// [`read_log`] on the file's bytes already in memory (plain, bzip2 or gzip); `path` only
/// names the file in errors. Compressed data decompresses to at most
/// [`limits::max_decompressed_bytes`].
pub fn parse_log_bytes(path: &Path, raw: &[u8], repair: bool) -> Result<CarmenLog> {
    parse_log_bytes_limited(path, raw, repair, limits::max_decompressed_bytes()?)
}

/// [`parse_log_bytes`] with compressed data refused beyond `limit` decompressed bytes.
pub fn parse_log_bytes_limited(
    path: &Path,
    raw: &[u8],
    repair: bool,
    limit: u64,
) -> Result<CarmenLog> {
    let mut parser = LogParser::new(path);
    if raw.starts_with(b"BZh") {
        if let Some(log) = parse_bzip2_in_parallel(path, raw, repair, limit)? {
            return Ok(log);
        }
        let decoder = bzip2::read::MultiBzDecoder::new(raw);
        parse_streaming(&mut parser, decoder, "bzip2", limit)?;
    } else if raw.starts_with(&[0x1f, 0x8b]) {
        let decoder = flate2::read::MultiGzDecoder::new(raw);
        parse_streaming(&mut parser, decoder, "gzip", limit)?;
    } else {
        parser.text(&String::from_utf8_lossy(raw))?;
    }
    Ok(parser.finish(repair))
}

/// A bzip2 log decoded block by block on every core while this thread parses
/// ([`bzip2_blocks`]), or `None` when it does not split (one block, one core, or a layout a
/// well-formed file does not have): then the sequential decoder reads it from the start and
/// reports any damage. The text parsed is the same either way, cut at line ends.
fn parse_bzip2_in_parallel(
    path: &Path,
    raw: &[u8],
    repair: bool,
    limit: u64,
) -> Result<Option<CarmenLog>> {
    let threads = crate::base::cores::available_cores();
    let mut parser = LogParser::new(path);
    let mut carry: Vec<u8> = Vec::new();
    let outcome = bzip2_blocks::decode_parallel(raw, limit, threads, |block| {
        carry.extend_from_slice(block);
        parser.complete_lines(&mut carry)
    });
    match outcome {
        Decoded::Done => {
            parser.text(&String::from_utf8_lossy(&carry))?;
            Ok(Some(parser.finish(repair)))
        }
        Decoded::Unsplit => Ok(None),
        Decoded::TooLarge => Err(Error::file(path, limits::too_large("bzip2 data", limit))),
        Decoded::Sink(e) => Err(e),
    }
}

/// The next `size` bytes of `decoder` (fewer only at its end).
fn next_chunk(decoder: &mut impl Read, size: u64) -> std::io::Result<Vec<u8>> {
    let mut buf = Vec::new();
    decoder.by_ref().take(size).read_to_end(&mut buf)?;
    Ok(buf)
}

/// Decompressed bytes handed from the decompressing thread to the parser at a time.
#[cfg(not(fuzzing))]
const CHUNK: u64 = 1 << 20;
/// Under the fuzzer (`cargo fuzz` sets `cfg(fuzzing)`) 16 KiB: the same code, but an input
/// reaches the threaded path without inflating a megabyte, which kept the target near 120
/// executions a second.
#[cfg(fuzzing)]
const CHUNK: u64 = 16 << 10;

/// Decompresses on a second thread while this one parses (decompression dominates: ~0.4 s
/// for Intel's 16 MB), handing over [`CHUNK`]s (1 MiB) cut at line ends. The first chunk is
/// decompressed on this thread: a log shorter than one chunk needs no second thread. More than
/// `limit` decompressed bytes are refused (the decoder is never asked for more).
fn parse_streaming(
    parser: &mut LogParser<'_>,
    decoder: impl Read + Send,
    format: &str,
    limit: u64,
) -> Result<()> {
    let path = parser.path;
    let corrupt =
        |e: std::io::Error| Error::file(path, format!("corrupt or truncated {format} data: {e}"));
    let too_large = || Error::file(path, limits::too_large(&format!("{format} data"), limit));
    let mut decoder = decoder.take(limit.saturating_add(1));
    let first = next_chunk(&mut decoder, CHUNK).map_err(corrupt)?;
    let mut total = first.len() as u64;
    if total > limit {
        return Err(too_large());
    }
    if total < CHUNK {
        return parser.text(&String::from_utf8_lossy(&first));
    }
    let (tx, rx) = std::sync::mpsc::sync_channel::<std::io::Result<Vec<u8>>>(4);
    std::thread::scope(|scope| {
        scope.spawn(move || {
            loop {
                let message = next_chunk(&mut decoder, CHUNK);
                let done = message
                    .as_ref()
                    .map_or(true, |buf| (buf.len() as u64) < CHUNK);
                // The parser hung up (it found a bad line): stop decompressing.
                if tx.send(message).is_err() || done {
                    return;
                }
            }
        });
        let mut carry: Vec<u8> = first;
        parser.complete_lines(&mut carry)?;
        for chunk in rx {
            let chunk = chunk.map_err(corrupt)?;
            total += chunk.len() as u64;
            if total > limit {
                return Err(too_large());
            }
            carry.extend_from_slice(&chunk);
            parser.complete_lines(&mut carry)?;
        }
        parser.text(&String::from_utf8_lossy(&carry))
    })
}

/// Per-line context for error messages.
struct LineCtx<'a> {
    path: &'a Path,
    line: usize,
    tag: &'a str,
}

impl LineCtx<'_> {
    fn err(&self, msg: impl std::fmt::Display) -> Error {
        Error::file(self.path, format!("line {}: {} {msg}", self.line, self.tag))
    }

    fn num(&self, fields: &[&str], i: usize) -> Result<f64> {
        fields[i]
            .parse::<f64>()
            .map_err(|_| self.err(format!("field {i} is not a number: \"{}\"", fields[i])))
    }

    fn finite(&self, fields: &[&str], i: usize, what: &str) -> Result<f64> {
        let x = self.num(fields, i)?;
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.err(format!("has a non-finite {what} ({x}) in field {i}")))
        }
    }

    fn count(&self, fields: &[&str], i: usize) -> Result<usize> {
        fields[i]
            .parse::<usize>()
            .map_err(|_| self.err(format!("field {i} is not a count: \"{}\"", fields[i])))
    }

    fn need(&self, fields: &[&str], n: usize, why: &str) -> Result<()> {
        if fields.len() == n {
            Ok(())
        } else {
            Err(self.err(format!("has {} fields, expected {n}{why}", fields.len())))
        }
    }

    fn pose(&self, fields: &[&str], i: usize) -> Result<[f64; 3]> {
        Ok([
            self.finite(fields, i, "pose")?,
            self.finite(fields, i + 1, "pose")?,
            self.finite(fields, i + 2, "pose")?,
        ])
    }

    /// The trailing `ipc_timestamp ipc_hostname logger_timestamp` starting at `i`.
    fn stamps(&self, fields: &[&str], i: usize) -> Result<(f64, f64)> {
        Ok((
            self.finite(fields, i, "ipc_timestamp")?,
            self.finite(fields, i + 2, "logger_timestamp")?,
        ))
    }

    fn ranges(&self, fields: &[&str]) -> Result<Vec<f32>> {
        fields
            .iter()
            .enumerate()
            .map(|(k, f)| {
                f.parse::<f32>()
                    .map_err(|_| self.err(format!("range {k} is not a number: \"{f}\"")))
            })
            .collect()
    }
}

/// Tags that are valid CARMEN messages but carry nothing the pipeline uses.
const SKIPPED_TAGS: &[&str] = &[
    "RLASER",
    "RAWLASER1",
    "RAWLASER2",
    "RAWLASER3",
    "RAWLASER4",
    "ROBOTLASER2",
    "TRUEPOS",
    "NEFF",
    "SYNC",
    "GPSNMEA",
    "NMEAGGA",
    "NMEARMC",
    "NMEA-GGA",
    "NMEA-RMC",
    "SONAR",
    "BUMPER",
    "SCANMARK",
    "POSITIONLASER",
    "VECTORMOVE",
    "ROBOTVELOCITY",
    "FOLLOWTRAJECTORY",
    "BASEVELOCITY",
    "IMU",
    "ODOM_ACK",
];

/// Parses log text; `path` is only used in messages.
pub fn parse_log(path: &Path, text: &str, repair: bool) -> Result<CarmenLog> {
    let mut parser = LogParser::new(path);
    parser.text(text)?;
    Ok(parser.finish(repair))
}

/// The digits of a logged time stamp that the leading-zero repair needs.
type StampDigits = Option<(i64, u32, u8)>;

/// `"976052858.404130"` → (976052858, 404130, 1 trailing zero); `None` unless the fraction
/// has exactly 6 digits.
fn stamp_digits(text: &str) -> StampDigits {
    let (int_part, frac) = text.split_once('.')?;
    if frac.len() != 6 || !frac.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let zeros = frac.len() - frac.trim_end_matches('0').len();
    Some((int_part.parse().ok()?, frac.parse().ok()?, zeros as u8))
}

/// Incremental parser: feed text (whole lines) with [`LogParser::text`], then
/// [`LogParser::finish`].
struct LogParser<'a> {
    path: &'a Path,
    log: CarmenLog,
    /// Lines seen so far.
    line: usize,
    /// Per stream (ODOM, FLASER, ROBOTLASER1): each stamp's digits.
    digits: [Vec<StampDigits>; 3],
}

impl<'a> LogParser<'a> {
    fn new(path: &'a Path) -> Self {
        Self {
            path,
            log: CarmenLog::default(),
            line: 0,
            digits: [Vec::new(), Vec::new(), Vec::new()],
        }
    }

    /// Parses the complete lines at the front of `carry`, keeping the rest (a line cut between
    /// two decompressed pieces) for the next piece.
    fn complete_lines(&mut self, carry: &mut Vec<u8>) -> Result<()> {
        if let Some(last_newline) = carry.iter().rposition(|&b| b == b'\n') {
            self.text(&String::from_utf8_lossy(&carry[..=last_newline]))?;
            carry.drain(..=last_newline);
        }
        Ok(())
    }

    fn text(&mut self, text: &str) -> Result<()> {
        let mut fields: Vec<&str> = Vec::with_capacity(512);
        for raw_line in text.lines() {
            self.line += 1;
            let line = raw_line.trim_start();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            fields.clear();
            fields.extend(line.split_ascii_whitespace());
            if !fields.is_empty() {
                self.message(&fields)?;
            }
        }
        Ok(())
    }

    fn message(&mut self, fields: &[&str]) -> Result<()> {
        let log = &mut self.log;
        let tag = fields[0];
        let line = self.line;
        let ctx = LineCtx {
            path: self.path,
            line,
            tag,
        };
        match tag {
            "ODOM" => {
                ctx.need(fields, 10, "")?;
                let (ipc, logger) = ctx.stamps(fields, 7)?;
                log.odom.push(OdomMessage {
                    pose: ctx.pose(fields, 1)?,
                    tv: ctx.num(fields, 4)?,
                    rv: ctx.num(fields, 5)?,
                    accel: ctx.num(fields, 6)?,
                    ipc_timestamp: ipc,
                    time_s: ipc,
                    logger_timestamp: logger,
                    line,
                });
                self.digits[0].push(stamp_digits(fields[7]));
            }
            "FLASER" => {
                if fields.len() < 2 {
                    return Err(ctx.err("has no beam count"));
                }
                let n = ctx.count(fields, 1)?;
                ctx.need(fields, n.saturating_add(11), &format!(" for {n} ranges"))?;
                let (ipc, logger) = ctx.stamps(fields, n + 8)?;
                log.flaser.push(LaserMessage {
                    kind: LaserKind::Flaser,
                    ranges: ctx.ranges(&fields[2..2 + n])?,
                    start_angle_rad: None,
                    angular_resolution_rad: None,
                    max_range_m: None,
                    laser_pose: ctx.pose(fields, n + 2)?,
                    robot_pose: ctx.pose(fields, n + 5)?,
                    ipc_timestamp: ipc,
                    time_s: ipc,
                    logger_timestamp: logger,
                    line,
                });
                self.digits[1].push(stamp_digits(fields[n + 8]));
            }
            "ROBOTLASER1" => {
                if fields.len() < 10 {
                    return Err(ctx.err(format!("has {} fields, too few", fields.len())));
                }
                let n = ctx.count(fields, 8)?;
                let rem_at = n.saturating_add(9);
                if fields.len() <= rem_at {
                    return Err(ctx.err(format!(
                        "has {} fields, too few for {n} ranges",
                        fields.len()
                    )));
                }
                let k = ctx.count(fields, rem_at)?;
                let pose_at = rem_at.saturating_add(1).saturating_add(k);
                ctx.need(
                    fields,
                    pose_at.saturating_add(14),
                    &format!(" for {n} ranges and {k} remissions"),
                )?;
                let (ipc, logger) = ctx.stamps(fields, pose_at + 11)?;
                let start = ctx.finite(fields, 2, "start_angle")?;
                let res = ctx.finite(fields, 4, "angular_res")?;
                if res <= 0.0 {
                    return Err(ctx.err(format!("has a non-positive angular_res {res}")));
                }
                log.robotlaser.push(LaserMessage {
                    kind: LaserKind::RobotLaser1,
                    ranges: ctx.ranges(&fields[9..9 + n])?,
                    start_angle_rad: Some(start),
                    angular_resolution_rad: Some(res),
                    max_range_m: Some(ctx.num(fields, 5)?),
                    laser_pose: ctx.pose(fields, pose_at)?,
                    robot_pose: ctx.pose(fields, pose_at + 3)?,
                    ipc_timestamp: ipc,
                    time_s: ipc,
                    logger_timestamp: logger,
                    line,
                });
                self.digits[2].push(stamp_digits(fields[pose_at + 11]));
            }
            "PARAM" => {
                // Files write `PARAM name value [ipc_ts] host logger_ts`; only name and value
                // matter.
                if fields.len() < 3 {
                    return Err(ctx.err(format!(
                        "has {} fields, expected at least 3 (PARAM name value)",
                        fields.len()
                    )));
                }
                log.params
                    .push((fields[1].to_string(), fields[2].to_string()));
            }
            _ if SKIPPED_TAGS.contains(&tag) => log.skipped_lines += 1,
            _ => log.unknown_lines += 1,
        }
        Ok(())
    }

    /// Repairs the time stamps (when `repair`) and returns the log.
    fn finish(mut self, repair: bool) -> CarmenLog {
        let log = &mut self.log;
        let mut odom_t: Vec<f64> = log.odom.iter().map(|m| m.ipc_timestamp).collect();
        let mut flaser_t: Vec<f64> = log.flaser.iter().map(|m| m.ipc_timestamp).collect();
        let mut robot_t: Vec<f64> = log.robotlaser.iter().map(|m| m.ipc_timestamp).collect();
        if repair {
            let glitch = has_leading_zero_glitch(&[&odom_t, &flaser_t, &robot_t]);
            log.repaired_time_stamps = repair_stream(&mut odom_t, &self.digits[0], glitch)
                + repair_stream(&mut flaser_t, &self.digits[1], glitch)
                + repair_stream(&mut robot_t, &self.digits[2], glitch);
        }
        for (m, t) in log.odom.iter_mut().zip(&odom_t) {
            m.time_s = *t;
        }
        for (m, t) in log.flaser.iter_mut().zip(&flaser_t) {
            m.time_s = *t;
        }
        for (m, t) in log.robotlaser.iter_mut().zip(&robot_t) {
            m.time_s = *t;
        }
        self.log
    }
}

fn check_monotone(path: &Path, tag: &str, times: impl Iterator<Item = (f64, usize)>) -> Result<()> {
    let mut prev: Option<(f64, usize)> = None;
    for (t, line) in times {
        if let Some((tp, lp)) = prev
            && t < tp
        {
            return Err(Error::file(
                path,
                format!(
                    "line {line}: {tag} time stamp {t:.6} goes backwards (previous {tp:.6} at line {lp})"
                ),
            ));
        }
        prev = Some((t, line));
    }
    Ok(())
}

/// True when no time stamp of the log has a fractional part below 0.1 s although there are
/// at least 100 of them: the log was written with `printf("%d.%d", sec, usec)`, which drops
/// the leading zeros of the microseconds (the Intel log: 976052858.040413 is printed as
/// 976052858.404130). A genuine log has ~10% of its stamps there.
pub fn has_leading_zero_glitch(streams: &[&[f64]]) -> bool {
    let total: usize = streams.iter().map(|s| s.len()).sum();
    total >= 100
        && streams
            .iter()
            .flat_map(|s| s.iter())
            .all(|t| t - t.floor() >= 0.1)
}

/// Makes one message stream's time stamps monotone where the log's own clock glitches allow
/// it, returning how many stamps changed (`texts` are the stamps as written).
///
/// 1. With `leading_zero_glitch` (see [`has_leading_zero_glitch`]), each stamp whose
///    6-digit fraction ends in z ≥ 1 zeros may really be `sec + frac / 10^k` (k ≤ z). The
///    choice per stamp is a 2-criterion shortest path (Viterbi) over the stream: fewest
///    backward steps, then the smallest sum of squared steps (regular spacing), then the
///    fewest changes.
/// 2. A single stamp out of order between two ordered neighbours is replaced by their mean
///    (when either of the two stamps of a backward step could be the odd one, the choice giving
///    the more regular spacing wins).
///
/// Anything still going backwards is left for the caller to report.
pub fn repair_time_stamps(times: &mut [f64], texts: &[&str], leading_zero_glitch: bool) -> usize {
    let digits: Vec<StampDigits> = texts.iter().map(|t| stamp_digits(t)).collect();
    repair_stream(times, &digits, leading_zero_glitch)
}

fn repair_stream(times: &mut [f64], digits: &[StampDigits], leading_zero_glitch: bool) -> usize {
    let original = times.to_vec();
    if leading_zero_glitch && times.len() == digits.len() {
        viterbi_leading_zeros(times, digits);
    }
    repair_isolated_outliers(times);
    times
        .iter()
        .zip(&original)
        .filter(|(a, b)| a.to_bits() != b.to_bits())
        .count()
}

/// Candidate true values of one stamp under the leading-zero glitch (the stamp itself first).
fn glitch_candidates(t: f64, digits: StampDigits) -> Vec<f64> {
    let mut out = vec![t];
    let Some((sec, frac, zeros)) = digits else {
        return out;
    };
    if t - t.floor() < 0.1 {
        return out;
    }
    for k in 1..=i32::from(zeros.min(5)) {
        out.push(sec as f64 + f64::from(frac) / 10f64.powi(6 + k));
    }
    out
}

fn viterbi_leading_zeros(times: &mut [f64], digits: &[StampDigits]) {
    let n = times.len();
    if n == 0 {
        return;
    }
    let options: Vec<Vec<f64>> = times
        .iter()
        .zip(digits)
        .map(|(&t, &d)| glitch_candidates(t, d))
        .collect();
    // Cost: (backward steps, sum of squared steps + 1e-9 per change level).
    type Cost = (u32, f64);
    let better = |a: Cost, b: Cost| a.0 < b.0 || (a.0 == b.0 && a.1 < b.1);
    let mut cost: Vec<Cost> = (0..options[0].len())
        .map(|k| (0, 1e-9 * k as f64))
        .collect();
    let mut back: Vec<Vec<u8>> = vec![vec![0; options[0].len()]];
    for i in 1..n {
        let mut next_cost = Vec::with_capacity(options[i].len());
        let mut next_back = Vec::with_capacity(options[i].len());
        for (k, &v) in options[i].iter().enumerate() {
            let mut best: Option<(Cost, u8)> = None;
            for (p, &vp) in options[i - 1].iter().enumerate() {
                let step = v - vp;
                let c = (
                    cost[p].0 + u32::from(step < 0.0),
                    cost[p].1 + step * step + 1e-9 * k as f64,
                );
                if best.is_none_or(|(b, _)| better(c, b)) {
                    best = Some((c, p as u8));
                }
            }
            let (c, p) = best.unwrap_or(((u32::MAX, f64::INFINITY), 0));
            next_cost.push(c);
            next_back.push(p);
        }
        cost = next_cost;
        back.push(next_back);
    }
    let mut k = (0..cost.len())
        .reduce(|a, b| if better(cost[b], cost[a]) { b } else { a })
        .unwrap_or(0);
    for i in (0..n).rev() {
        times[i] = options[i][k];
        k = usize::from(back[i][k]);
    }
}

fn repair_isolated_outliers(times: &mut [f64]) {
    let n = times.len();
    for i in 1..n {
        if times[i] >= times[i - 1] {
            continue;
        }
        // Low outlier at i: its neighbours are ordered without it.
        let low = (i + 1 == n || times[i + 1] >= times[i - 1]).then(|| {
            if i + 1 == n {
                times[i - 1]
            } else {
                0.5 * (times[i - 1] + times[i + 1])
            }
        });
        // High outlier at i−1.
        let high = (i == 1 || times[i] >= times[i - 2]).then(|| {
            if i == 1 {
                times[i]
            } else {
                0.5 * (times[i - 2] + times[i])
            }
        });
        // Both fit: keep the one giving the more regular spacing over the window.
        let lo = i.saturating_sub(2);
        let hi = (i + 2).min(n);
        let roughness = |j: usize, v: f64| {
            let w: Vec<f64> = (lo..hi)
                .map(|k| if k == j { v } else { times[k] })
                .collect();
            w.windows(2).map(|p| (p[1] - p[0]).powi(2)).sum::<f64>()
        };
        match (low, high) {
            (Some(v), None) => times[i] = v,
            (None, Some(v)) => times[i - 1] = v,
            (Some(vl), Some(vh)) => {
                if roughness(i, vl) <= roughness(i - 1, vh) {
                    times[i] = vl;
                } else {
                    times[i - 1] = vh;
                }
            }
            (None, None) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_step_rules() {
        let pi = std::f64::consts::PI;
        assert_eq!(FlaserAngleStep::Auto.step_rad(180), pi / 180.0);
        assert_eq!(FlaserAngleStep::Auto.step_rad(361), pi / 360.0);
        assert_eq!(FlaserAngleStep::PiOverNMinus1.step_rad(180), pi / 179.0);
    }

    #[test]
    fn glitched_stamps_are_repaired() {
        // Intel lines 23-28 style: .940967, [.040413 written .404130], .109126, .139632.
        let texts = ["857.940967", "858.404130", "858.139632", "858.239999"];
        let mut t: Vec<f64> = texts.iter().map(|s| s.parse().unwrap()).collect();
        let n = repair_time_stamps(&mut t, &texts, true);
        assert_eq!(n, 1);
        assert!((t[1] - 858.040413).abs() < 1e-9);
        // Without the glitch flag only the isolated-outlier rule applies.
        let mut t2: Vec<f64> = texts.iter().map(|s| s.parse().unwrap()).collect();
        repair_time_stamps(&mut t2, &texts, false);
        assert!(t2.windows(2).all(|w| w[0] <= w[1]));
    }
}
