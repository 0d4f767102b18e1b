//! Decoders for the three message types the 2D pipeline needs, in both wire formats:
//! ROS 1 serialisation (little-endian, packed, `std_msgs/Header` with `seq`) and ROS 2 CDR
//! (a 4-byte encapsulation header, then primitives aligned to their size from the end of it;
//! strings carry their NUL; no `seq`). Only the fields used are kept; the rest is skipped
//! (read and checked for length, so a short message is an error rather than garbage).

use crate::geometry::Rigid3;

/// The two wire formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wire {
    /// ROS 1 bags.
    Ros1,
    /// ROS 2 bags (`serialization_format: cdr`).
    Cdr,
}

/// A decoding failure, as one line (the caller adds file, topic and message number).
pub type DecodeResult<T> = std::result::Result<T, String>;

/// A cursor over one serialised message.
struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
    /// CDR: offset that alignment is measured from (4, after the encapsulation header).
    origin: usize,
    /// CDR: aligned primitives; ROS 1: packed.
    aligned: bool,
    big_endian: bool,
}

impl<'a> Reader<'a> {
    fn new(data: &'a [u8], wire: Wire) -> DecodeResult<Self> {
        match wire {
            Wire::Ros1 => Ok(Self {
                data,
                pos: 0,
                origin: 0,
                aligned: false,
                big_endian: false,
            }),
            Wire::Cdr => {
                // Encapsulation kind: 0x0000 CDR_BE, 0x0001 CDR_LE (what ROS 2 writes).
                let big_endian = match data.get(..2) {
                    Some([0, 0]) => true,
                    Some([0, 1]) => false,
                    Some(kind) => {
                        return Err(format!(
                            "unsupported CDR encapsulation {kind:02x?} (expected plain CDR 00 00 or 00 01)"
                        ));
                    }
                    None => return Err(format!("{} bytes, too short for CDR", data.len())),
                };
                if data.len() < 4 {
                    return Err(format!("{} bytes, too short for CDR", data.len()));
                }
                Ok(Self {
                    data,
                    pos: 4,
                    origin: 4,
                    aligned: true,
                    big_endian,
                })
            }
        }
    }

    fn take<const N: usize>(&mut self) -> DecodeResult<[u8; N]> {
        if self.aligned {
            let misalign = (self.pos - self.origin) % N;
            if misalign != 0 {
                self.pos += N - misalign;
            }
        }
        let end = self.pos + N;
        let bytes = self
            .data
            .get(self.pos..end)
            .ok_or_else(|| self.short(end))?;
        self.pos = end;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        if self.big_endian {
            out.reverse();
        }
        Ok(out)
    }

    fn short(&self, needed: usize) -> String {
        format!(
            "message ends after {} bytes, {needed} needed",
            self.data.len()
        )
    }

    fn u32(&mut self) -> DecodeResult<u32> {
        self.take::<4>().map(u32::from_le_bytes)
    }

    fn i32(&mut self) -> DecodeResult<i32> {
        self.take::<4>().map(i32::from_le_bytes)
    }

    fn f32(&mut self) -> DecodeResult<f32> {
        self.take::<4>().map(f32::from_le_bytes)
    }

    fn f64(&mut self) -> DecodeResult<f64> {
        self.take::<8>().map(f64::from_le_bytes)
    }

    /// A sequence length, checked against the bytes left (each element ≥ `min_size` bytes) so
    /// a corrupt length cannot ask for gigabytes.
    fn len(&mut self, min_size: usize) -> DecodeResult<usize> {
        let n = self.u32()? as usize;
        let left = self.data.len().saturating_sub(self.pos);
        if n.saturating_mul(min_size) > left {
            return Err(format!(
                "sequence of {n} elements at byte {} exceeds the {left} bytes left",
                self.pos
            ));
        }
        Ok(n)
    }

    fn string(&mut self) -> DecodeResult<String> {
        let n = self.len(1)?;
        let end = self.pos + n;
        let mut bytes = &self.data[self.pos..end];
        self.pos = end;
        // CDR strings include their terminating NUL.
        if self.aligned {
            bytes = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        }
        String::from_utf8(bytes.to_vec()).map_err(|_| "a string is not UTF-8".to_string())
    }

    fn f32_sequence(&mut self) -> DecodeResult<Vec<f32>> {
        let n = self.len(4)?;
        (0..n).map(|_| self.f32()).collect()
    }

    fn skip_f32_sequence(&mut self) -> DecodeResult<()> {
        let n = self.len(4)?;
        if n > 0 {
            self.f32()?;
            self.pos += 4 * (n - 1);
        }
        Ok(())
    }

    fn f64s<const N: usize>(&mut self) -> DecodeResult<[f64; N]> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    /// `std_msgs/Header`: (stamp in s, frame_id).
    fn header(&mut self, wire: Wire) -> DecodeResult<(f64, String)> {
        if wire == Wire::Ros1 {
            self.u32()?; // seq
        }
        let sec = match wire {
            Wire::Ros1 => f64::from(self.u32()?),
            Wire::Cdr => f64::from(self.i32()?),
        };
        let nsec = self.u32()?;
        let frame_id = self.string()?;
        Ok((sec + f64::from(nsec) * 1e-9, frame_id))
    }

    /// `geometry_msgs/Pose` or `Transform`: translation (x, y, z) then quaternion (x, y, z, w).
    fn pose(&mut self) -> DecodeResult<Rigid3> {
        let t = self.f64s::<3>()?;
        let q = self.f64s::<4>()?;
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm.is_finite() && norm > 1e-6 && t.iter().all(|v| v.is_finite())) {
            return Err(format!(
                "a pose is not finite or its quaternion is zero: {t:?} {q:?}"
            ));
        }
        Ok(Rigid3::from_translation_quaternion(t, q))
    }
}

/// `sensor_msgs/LaserScan` (intensities skipped).
#[derive(Clone, Debug, PartialEq)]
pub struct LaserScan {
    /// Header stamp (s).
    pub stamp_s: f64,
    pub frame_id: String,
    pub angle_min_rad: f32,
    pub angle_max_rad: f32,
    pub angle_increment_rad: f32,
    pub range_min_m: f32,
    pub range_max_m: f32,
    pub ranges_m: Vec<f32>,
}

/// `nav_msgs/Odometry`: the pose of `child_frame_id` in `frame_id` (twist and covariances
/// skipped).
#[derive(Clone, Debug, PartialEq)]
pub struct Odometry {
    pub stamp_s: f64,
    pub frame_id: String,
    pub child_frame_id: String,
    pub pose: Rigid3,
}

/// One `geometry_msgs/TransformStamped`: `T_frame_child`.
#[derive(Clone, Debug, PartialEq)]
pub struct Transform {
    pub stamp_s: f64,
    pub frame_id: String,
    pub child_frame_id: String,
    pub t_frame_child: Rigid3,
}

pub fn decode_laser_scan(data: &[u8], wire: Wire) -> DecodeResult<LaserScan> {
    let mut r = Reader::new(data, wire)?;
    let (stamp_s, frame_id) = r.header(wire)?;
    let angle_min_rad = r.f32()?;
    let angle_max_rad = r.f32()?;
    let angle_increment_rad = r.f32()?;
    let _time_increment_s = r.f32()?;
    let _scan_time_s = r.f32()?;
    let range_min_m = r.f32()?;
    let range_max_m = r.f32()?;
    let ranges_m = r.f32_sequence()?;
    r.skip_f32_sequence()?; // intensities
    Ok(LaserScan {
        stamp_s,
        frame_id,
        angle_min_rad,
        angle_max_rad,
        angle_increment_rad,
        range_min_m,
        range_max_m,
        ranges_m,
    })
}

pub fn decode_odometry(data: &[u8], wire: Wire) -> DecodeResult<Odometry> {
    let mut r = Reader::new(data, wire)?;
    let (stamp_s, frame_id) = r.header(wire)?;
    let child_frame_id = r.string()?;
    let pose = r.pose()?;
    r.f64s::<36>()?; // pose covariance: read so that a short message is an error
    Ok(Odometry {
        stamp_s,
        frame_id,
        child_frame_id,
        pose,
    })
}

pub fn decode_tf_message(data: &[u8], wire: Wire) -> DecodeResult<Vec<Transform>> {
    let mut r = Reader::new(data, wire)?;
    // A TransformStamped is at least 2 stamp words, 2 string lengths and 7 doubles.
    let n = r.len(4 * 4 + 7 * 8)?;
    (0..n)
        .map(|_| {
            let (stamp_s, frame_id) = r.header(wire)?;
            let child_frame_id = r.string()?;
            let t_frame_child = r.pose()?;
            Ok(Transform {
                stamp_s,
                frame_id,
                child_frame_id,
                t_frame_child,
            })
        })
        .collect()
}

/// A tiny serialiser for the tests: writes what [`Reader`] reads.
#[cfg(test)]
pub(crate) mod encode {
    use super::Wire;

    pub struct Writer {
        pub data: Vec<u8>,
        wire: Wire,
    }

    impl Writer {
        pub fn new(wire: Wire) -> Self {
            let data = match wire {
                Wire::Ros1 => Vec::new(),
                Wire::Cdr => vec![0, 1, 0, 0],
            };
            Self { data, wire }
        }

        fn align(&mut self, n: usize) {
            if self.wire == Wire::Cdr {
                while !(self.data.len() - 4).is_multiple_of(n) {
                    self.data.push(0xAA);
                }
            }
        }

        pub fn u32(&mut self, v: u32) {
            self.align(4);
            self.data.extend(v.to_le_bytes());
        }

        pub fn f32(&mut self, v: f32) {
            self.align(4);
            self.data.extend(v.to_le_bytes());
        }

        pub fn f64(&mut self, v: f64) {
            self.align(8);
            self.data.extend(v.to_le_bytes());
        }

        pub fn string(&mut self, s: &str) {
            let nul = usize::from(self.wire == Wire::Cdr);
            self.u32((s.len() + nul) as u32);
            self.data.extend(s.as_bytes());
            if nul == 1 {
                self.data.push(0);
            }
        }

        pub fn header(&mut self, sec: u32, nsec: u32, frame: &str) {
            if self.wire == Wire::Ros1 {
                self.u32(7); // seq
            }
            self.u32(sec);
            self.u32(nsec);
            self.string(frame);
        }

        pub fn pose(&mut self, t: [f64; 3], q: [f64; 4]) {
            for v in t.into_iter().chain(q) {
                self.f64(v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::encode::Writer;
    use super::*;

    fn scan_bytes(wire: Wire) -> Vec<u8> {
        let mut w = Writer::new(wire);
        w.header(976052858, 404_130_000, "laser");
        for v in [-1.5707964f32, 1.553_343, 0.017453292, 0.0, 0.0, 0.0, 81.82] {
            w.f32(v);
        }
        w.u32(3);
        for r in [1.25f32, f32::INFINITY, f32::NAN] {
            w.f32(r);
        }
        w.u32(0); // no intensities
        w.data
    }

    #[test]
    fn laser_scan_in_both_wire_formats() {
        for wire in [Wire::Ros1, Wire::Cdr] {
            let s = decode_laser_scan(&scan_bytes(wire), wire).unwrap();
            assert_eq!(s.frame_id, "laser");
            assert!((s.stamp_s - 976052858.40413).abs() < 1e-6, "{}", s.stamp_s);
            assert_eq!(s.angle_increment_rad, 0.017453292);
            assert_eq!(s.range_max_m, 81.82);
            assert_eq!(s.ranges_m[0], 1.25);
            assert_eq!(s.ranges_m[1], f32::INFINITY);
            assert!(s.ranges_m[2].is_nan());
        }
    }

    #[test]
    fn truncated_messages_are_errors_not_panics() {
        let full = scan_bytes(Wire::Cdr);
        for n in 0..full.len() {
            assert!(
                decode_laser_scan(&full[..n], Wire::Cdr).is_err(),
                "{n} bytes"
            );
        }
        // A corrupt sequence length is refused before allocating.
        let mut huge = full.clone();
        let at = huge.len() - 4 - 12 - 4;
        huge[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = decode_laser_scan(&huge, Wire::Cdr).unwrap_err();
        assert!(e.contains("exceeds"), "{e}");
        let e = decode_laser_scan(&[0, 7, 0, 0, 1], Wire::Cdr).unwrap_err();
        assert!(e.contains("encapsulation"), "{e}");
    }

    #[test]
    fn odometry_and_tf_with_cdr_padding() {
        // The child frame "base_link" (10 bytes with NUL) leaves the doubles needing padding.
        let yaw = 0.3f64;
        let q = [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()];
        for wire in [Wire::Ros1, Wire::Cdr] {
            let mut w = Writer::new(wire);
            w.header(12, 500_000_000, "odom");
            w.string("base_link");
            w.pose([1.0, -2.0, 0.0], q);
            for _ in 0..36 {
                w.f64(0.0);
            }
            let o = decode_odometry(&w.data, wire).unwrap();
            assert_eq!((o.stamp_s, o.child_frame_id.as_str()), (12.5, "base_link"));
            let [x, y, th] = o.pose.to_rigid2().to_xy_yaw();
            assert!((x - 1.0).abs() < 1e-12 && (y + 2.0).abs() < 1e-12);
            assert!((th - yaw).abs() < 1e-12);

            let mut w = Writer::new(wire);
            w.u32(2);
            for child in ["base_link", "laser"] {
                w.header(3, 0, "odom");
                w.string(child);
                w.pose([0.5, 0.0, 0.1], [0.0, 0.0, 0.0, 1.0]);
            }
            let tf = decode_tf_message(&w.data, wire).unwrap();
            assert_eq!(tf.len(), 2);
            assert_eq!(tf[1].child_frame_id, "laser");
            assert_eq!(tf[1].t_frame_child.translation.x, 0.5);
        }
    }
}
