//! The primary (TCP 30001) and secondary (TCP 30002) client interface:
//! what the controller sends on connection, the robot's factory
//! calibration (the kinematics-info sub-package) in particular.
//!
//! # Framing (big-endian throughout)
//!
//! A package is `int32 length` (the whole package, these 5 header bytes
//! included), `uint8 type`, then the body. Types read here:
//!
//! - **20, robot message**: `uint64 timestamp, uint8 source, uint8
//!   message type`, then the message. Message type **3, version** (the
//!   first package on every connection): `int8 n, n bytes project name,
//!   uint8 major, uint8 minor, int32 bugfix, int32 build`, the rest is the
//!   build date (text);
//! - **16, robot state** (10 Hz on 30002, 10 Hz on 30001 too): a sequence
//!   of sub-packages, each `uint32 length` (its 5 header bytes included),
//!   `uint8 sub-type`, body. Sub-type **5, kinematics info**: `6 x uint32
//!   checksum, 6 x double DH theta, 6 x double DH a, 6 x double DH d, 6 x
//!   double DH alpha, uint32 calibration_status` (220 body bytes, 225 with
//!   the header). The DH values are the nominal model plus the robot's
//!   factory-calibration deltas (theta and alpha in rad, a and d in m).
//!   Other sub-packages are skipped by their length.
//!
//! This follows Universal_Robots_Client_Library (`primary_parser.h`,
//! `robot_state/kinematics_info.cpp`, `robot_message/version_message.cpp`):
//! a sub-package longer than what is parsed is accepted (newer software
//! may append fields); shorter, or a length running past its package, is
//! an error here ([`PrimaryError`]), never a silently wrong number.
//!
//! # Kinematics hash
//!
//! [`KinematicsInfo::hash`] names a calibration: `calib_` and 16 hex
//! digits of the 64-bit FNV-1a hash of the 24 DH values' IEEE-754
//! big-endian bytes, joint by joint in the order theta, d, a, alpha (the
//! order of the UR client library's `toHash`, whose value is
//! platform-dependent: it uses `std::hash`). A calibrated URDF written by
//! `tfa-calibrate` carries it ([`HASH_COMMENT`]); the deployed run compares
//! it with the robot's before moving.

use std::io::{ErrorKind, Read};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use super::dashboard::nonzero;
use super::error::{Result, Service, UrError};

/// TCP port of the primary client interface.
pub const PRIMARY_PORT: u16 = 30001;
/// TCP port of the secondary client interface.
pub const SECONDARY_PORT: u16 = 30002;
/// Package type of a robot-state package.
pub const ROBOT_STATE: u8 = 16;
/// Package type of a robot message.
pub const ROBOT_MESSAGE: u8 = 20;
/// Robot-message type of the version message.
pub const VERSION_MESSAGE: u8 = 3;
/// Robot-state sub-package type of the kinematics info.
pub const KINEMATICS_INFO: u8 = 5;
/// Bytes of a kinematics-info sub-package body (after its 5-byte header).
pub const KINEMATICS_INFO_BODY: usize = 6 * 4 + 4 * 6 * 8 + 4;
/// Package header bytes (`int32 length, uint8 type`).
pub const HEADER: usize = 5;
/// Largest package accepted (real ones are a few KB).
pub const MAX_PACKAGE: usize = 1 << 16;
/// The start of the comment line that records the kinematics hash in a
/// URDF (`<!-- tfa-kinematics-hash: calib_0123456789abcdef -->`).
pub const HASH_COMMENT: &str = "tfa-kinematics-hash:";

/// A primary-interface package that cannot be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PrimaryError {
    /// The package's length field is below the header or above
    /// [`MAX_PACKAGE`].
    #[error("package length {length} is outside {HEADER}..={MAX_PACKAGE}")]
    PackageLength {
        /// The length field.
        length: i64,
    },
    /// The bytes end before a field.
    #[error("{what}: needs {needed} bytes, {available} left")]
    Truncated {
        /// The field.
        what: &'static str,
        /// Bytes needed.
        needed: usize,
        /// Bytes left.
        available: usize,
    },
    /// A robot-state sub-package's length is below its header or runs
    /// past the package.
    #[error(
        "robot-state sub-package type {sub_type} at byte {offset}: length {length}, {available} bytes left in the package"
    )]
    SubPackageLength {
        /// The sub-package type (`None` when even that is missing).
        sub_type: u8,
        /// Offset of the sub-package in the package.
        offset: usize,
        /// Its length field.
        length: u32,
        /// Bytes left in the package from its start.
        available: usize,
    },
    /// The kinematics-info sub-package is shorter than its fields.
    #[error("kinematics-info sub-package has {got} body bytes, needs {KINEMATICS_INFO_BODY}")]
    KinematicsLength {
        /// Body bytes.
        got: usize,
    },
    /// A DH value is NaN or infinite.
    #[error("kinematics info: DH {field} of joint {joint} is {value}")]
    NonFinite {
        /// `theta`, `a`, `d` or `alpha`.
        field: &'static str,
        /// Joint, 1..=6.
        joint: usize,
        /// The value.
        value: f64,
    },
}

/// The robot's kinematics as the controller reports it (sub-package 5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KinematicsInfo {
    /// One checksum per joint (the controller's calibration checksums).
    pub checksums: [u32; 6],
    /// DH theta offsets, rad.
    pub theta: [f64; 6],
    /// DH a, m.
    pub a: [f64; 6],
    /// DH d, m.
    pub d: [f64; 6],
    /// DH alpha, rad.
    pub alpha: [f64; 6],
    /// Calibration status (documented as a byte; 4 bytes on the wire).
    pub calibration_status: u32,
}

const FRAC_PI_2: f64 = core::f64::consts::FRAC_PI_2;

impl KinematicsInfo {
    /// The nominal UR10 (CB3 / the UR10 of `codegen/robots/ur10.urdf`):
    /// theta 0, a = (0, -0.612, -0.5723, 0, 0, 0), d = (0.1273, 0, 0,
    /// 0.163941, 0.1157, 0.0922), alpha = (pi/2, 0, 0, pi/2, -pi/2, 0),
    /// checksums 0, status 0.
    pub const UR10_NOMINAL: KinematicsInfo = KinematicsInfo {
        checksums: [0; 6],
        theta: [0.0; 6],
        a: [0.0, -0.612, -0.5723, 0.0, 0.0, 0.0],
        d: [0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922],
        alpha: [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0],
        calibration_status: 0,
    };

    /// The calibration's name: `calib_` + 16 hex digits (see the module
    /// documentation).
    pub fn hash(&self) -> String {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for j in 0..6 {
            for v in [self.theta[j], self.d[j], self.a[j], self.alpha[j]] {
                for b in v.to_be_bytes() {
                    h ^= u64::from(b);
                    h = h.wrapping_mul(0x0000_0100_0000_01b3);
                }
            }
        }
        format!("calib_{h:016x}")
    }

    /// Every DH value finite.
    ///
    /// # Errors
    /// [`PrimaryError::NonFinite`] naming the first bad one.
    pub fn validate(&self) -> Result<(), PrimaryError> {
        for (field, v) in [
            ("theta", &self.theta),
            ("a", &self.a),
            ("d", &self.d),
            ("alpha", &self.alpha),
        ] {
            if let Some((j, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(PrimaryError::NonFinite {
                    field,
                    joint: j + 1,
                    value: *x,
                });
            }
        }
        Ok(())
    }

    /// The sub-package body (without its header).
    pub fn encode_body(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(KINEMATICS_INFO_BODY);
        for c in self.checksums {
            v.extend_from_slice(&c.to_be_bytes());
        }
        for arr in [&self.theta, &self.a, &self.d, &self.alpha] {
            for x in arr {
                v.extend_from_slice(&x.to_be_bytes());
            }
        }
        v.extend_from_slice(&self.calibration_status.to_be_bytes());
        v
    }

    /// Reads a sub-package body (trailing bytes are ignored, as newer
    /// software may add fields).
    ///
    /// # Errors
    /// [`PrimaryError::KinematicsLength`] when shorter than
    /// [`KINEMATICS_INFO_BODY`]; [`PrimaryError::NonFinite`].
    pub fn parse_body(body: &[u8]) -> Result<Self, PrimaryError> {
        if body.len() < KINEMATICS_INFO_BODY {
            return Err(PrimaryError::KinematicsLength { got: body.len() });
        }
        let mut r = Reader { buf: body, pos: 0 };
        let what = "kinematics info";
        let mut k = KinematicsInfo {
            checksums: [0; 6],
            theta: [0.0; 6],
            a: [0.0; 6],
            d: [0.0; 6],
            alpha: [0.0; 6],
            calibration_status: 0,
        };
        for c in &mut k.checksums {
            *c = r.u32(what)?;
        }
        for arr in [&mut k.theta, &mut k.a, &mut k.d, &mut k.alpha] {
            for x in arr.iter_mut() {
                *x = r.f64(what)?;
            }
        }
        k.calibration_status = r.u32(what)?;
        k.validate()?;
        Ok(k)
    }
}

/// The version message (the first package on a connection).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VersionMessage {
    /// Project name (`URControl`).
    pub project: String,
    /// Major version (3 CB3, 5 e-series).
    pub major: u8,
    /// Minor version.
    pub minor: u8,
    /// Bug-fix version.
    pub bugfix: i32,
    /// Build number.
    pub build: i32,
    /// Build date (text).
    pub build_date: String,
}

impl VersionMessage {
    /// The whole package (header, robot-message header with `timestamp`
    /// and source -1, the message).
    pub fn encode(&self, timestamp: u64) -> Vec<u8> {
        let mut body = Vec::new();
        body.extend_from_slice(&timestamp.to_be_bytes());
        body.push(0xff); // source -1
        body.push(VERSION_MESSAGE);
        let name = self.project.as_bytes();
        let n = name.len().min(127);
        body.push(n as u8);
        body.extend_from_slice(name.get(..n).unwrap_or(&[]));
        body.push(self.major);
        body.push(self.minor);
        body.extend_from_slice(&self.bugfix.to_be_bytes());
        body.extend_from_slice(&self.build.to_be_bytes());
        body.extend_from_slice(self.build_date.as_bytes());
        package(ROBOT_MESSAGE, &body)
    }
}

/// A package with its header.
pub fn package(ptype: u8, body: &[u8]) -> Vec<u8> {
    let len = (HEADER + body.len()) as i32;
    let mut v = Vec::with_capacity(HEADER + body.len());
    v.extend_from_slice(&len.to_be_bytes());
    v.push(ptype);
    v.extend_from_slice(body);
    v
}

/// A robot-state package of these sub-packages (type, body).
pub fn robot_state(subs: &[(u8, &[u8])]) -> Vec<u8> {
    let mut body = Vec::new();
    for (t, b) in subs {
        let len = (HEADER + b.len()) as u32;
        body.extend_from_slice(&len.to_be_bytes());
        body.push(*t);
        body.extend_from_slice(b);
    }
    package(ROBOT_STATE, &body)
}

/// What one package holds, as far as tfa reads it.
#[derive(Debug, Clone, PartialEq)]
pub enum Package {
    /// A version message.
    Version(VersionMessage),
    /// A robot state: its kinematics info if it has one, and the number
    /// of other sub-packages skipped.
    RobotState {
        /// Sub-package 5.
        kinematics: Option<KinematicsInfo>,
        /// Sub-packages of other types.
        skipped: usize,
    },
    /// Another package type, or another robot message (`type`,
    /// `message_type` when a robot message).
    Other {
        /// Package type.
        ptype: u8,
        /// The robot-message type, for type 20.
        message_type: Option<u8>,
    },
}

struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], PrimaryError> {
        let available = self.buf.len().saturating_sub(self.pos);
        let s =
            self.buf
                .get(self.pos..self.pos.saturating_add(n))
                .ok_or(PrimaryError::Truncated {
                    what,
                    needed: n,
                    available,
                })?;
        self.pos += n;
        Ok(s)
    }
    fn array<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], PrimaryError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N, what)?);
        Ok(a)
    }
    fn u8(&mut self, what: &'static str) -> Result<u8, PrimaryError> {
        Ok(self.array::<1>(what)?[0])
    }
    fn u32(&mut self, what: &'static str) -> Result<u32, PrimaryError> {
        Ok(u32::from_be_bytes(self.array(what)?))
    }
    fn i32(&mut self, what: &'static str) -> Result<i32, PrimaryError> {
        Ok(i32::from_be_bytes(self.array(what)?))
    }
    fn f64(&mut self, what: &'static str) -> Result<f64, PrimaryError> {
        Ok(f64::from_be_bytes(self.array(what)?))
    }
    fn rest(&mut self) -> &'a [u8] {
        let s = self.buf.get(self.pos..).unwrap_or(&[]);
        self.pos = self.buf.len();
        s
    }
}

/// The length a package header declares.
///
/// # Errors
/// [`PrimaryError::PackageLength`] outside `HEADER..=MAX_PACKAGE`.
pub fn package_length(header: [u8; 4]) -> Result<usize, PrimaryError> {
    let length = i32::from_be_bytes(header);
    match usize::try_from(length) {
        Ok(n) if (HEADER..=MAX_PACKAGE).contains(&n) => Ok(n),
        _ => Err(PrimaryError::PackageLength {
            length: i64::from(length),
        }),
    }
}

/// Parses one whole package (`buf` is exactly the package, header
/// included).
///
/// # Errors
/// A length field that disagrees with `buf`, a truncated field, a
/// sub-package length past the package, a short or non-finite kinematics
/// info ([`PrimaryError`]).
pub fn parse_package(buf: &[u8]) -> Result<Package, PrimaryError> {
    let mut r = Reader { buf, pos: 0 };
    let len = package_length(r.array("package length")?)?;
    if len != buf.len() {
        return Err(PrimaryError::Truncated {
            what: "package",
            needed: len,
            available: buf.len(),
        });
    }
    let ptype = r.u8("package type")?;
    match ptype {
        ROBOT_STATE => {
            let mut kinematics = None;
            let mut skipped = 0;
            while r.pos < buf.len() {
                let offset = r.pos;
                let available = buf.len() - offset;
                let length = r.u32("sub-package length")?;
                let sub_type = r.u8("sub-package type")?;
                let n = usize::try_from(length).unwrap_or(usize::MAX);
                if n < HEADER || n > available {
                    return Err(PrimaryError::SubPackageLength {
                        sub_type,
                        offset,
                        length,
                        available,
                    });
                }
                let body = r.take(n - HEADER, "sub-package body")?;
                if sub_type == KINEMATICS_INFO {
                    kinematics = Some(KinematicsInfo::parse_body(body)?);
                } else {
                    skipped += 1;
                }
            }
            Ok(Package::RobotState {
                kinematics,
                skipped,
            })
        }
        ROBOT_MESSAGE => {
            let _timestamp = r.array::<8>("robot-message timestamp")?;
            let _source = r.u8("robot-message source")?;
            let message_type = r.u8("robot-message type")?;
            if message_type != VERSION_MESSAGE {
                return Ok(Package::Other {
                    ptype,
                    message_type: Some(message_type),
                });
            }
            let n = usize::from(r.u8("version: project name length")? & 0x7f);
            let project = String::from_utf8_lossy(r.take(n, "version: project name")?).into_owned();
            let major = r.u8("version: major")?;
            let minor = r.u8("version: minor")?;
            let bugfix = r.i32("version: bugfix")?;
            let build = r.i32("version: build")?;
            let build_date = String::from_utf8_lossy(r.rest()).into_owned();
            Ok(Package::Version(VersionMessage {
                project,
                major,
                minor,
                bugfix,
                build,
                build_date,
            }))
        }
        _ => Ok(Package::Other {
            ptype,
            message_type: None,
        }),
    }
}

/// What [`read_kinematics`] read.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The version message, if one came before the kinematics info.
    pub version: Option<VersionMessage>,
    /// The kinematics info.
    pub kinematics: KinematicsInfo,
    /// Packages read before it (all of them, the one with it included).
    pub packages: usize,
}

/// Connects to the primary or secondary interface at `addr` and reads
/// packages until the first robot state with a kinematics-info
/// sub-package, for at most `timeout` in all.
///
/// # Errors
/// [`UrError::Connect`]; [`UrError::Timeout`] when no kinematics info
/// arrived within `timeout` (a CB3 before 3.6 never sends one);
/// [`UrError::ConnectionClosed`]; [`UrError::Primary`] for a package that
/// cannot be read (naming the field).
pub fn read_kinematics(addr: SocketAddr, timeout: Duration) -> Result<Calibration> {
    let timeout = nonzero(timeout);
    let mut stream =
        TcpStream::connect_timeout(&addr, timeout).map_err(|source| UrError::Connect {
            service: Service::Primary,
            addr,
            source,
        })?;
    let started = Instant::now();
    let what = "a robot state with the kinematics info";
    let timed_out = || UrError::Timeout {
        service: Service::Primary,
        addr,
        what,
        waited: timeout,
    };
    let mut read_exact = |buf: &mut [u8]| -> Result<()> {
        let mut got = 0;
        while got < buf.len() {
            let remaining = timeout.saturating_sub(started.elapsed());
            if remaining.is_zero() {
                return Err(timed_out());
            }
            stream
                .set_read_timeout(Some(remaining))
                .map_err(|e| UrError::from_io(Service::Primary, addr, what, timeout, e))?;
            match stream.read(buf.get_mut(got..).unwrap_or(&mut [])) {
                Ok(0) => {
                    return Err(UrError::ConnectionClosed {
                        service: Service::Primary,
                        addr,
                        what: "reading robot-state packages",
                    });
                }
                Ok(n) => got += n,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(UrError::from_io(Service::Primary, addr, what, timeout, e)),
            }
        }
        Ok(())
    };
    let mut version = None;
    let mut packages = 0;
    loop {
        let mut head = [0u8; 4];
        read_exact(&mut head)?;
        let len = package_length(head).map_err(|source| UrError::Primary { addr, source })?;
        let mut buf = vec![0u8; len];
        buf.get_mut(..4).unwrap_or(&mut []).copy_from_slice(&head);
        read_exact(buf.get_mut(4..).unwrap_or(&mut []))?;
        packages += 1;
        match parse_package(&buf).map_err(|source| UrError::Primary { addr, source })? {
            Package::Version(v) => version = Some(v),
            Package::RobotState {
                kinematics: Some(kinematics),
                ..
            } => {
                return Ok(Calibration {
                    version,
                    kinematics,
                    packages,
                });
            }
            _ => {}
        }
    }
}

/// The kinematics hash recorded in a URDF's text (the first
/// `<!-- tfa-kinematics-hash: calib_... -->` comment), if any.
pub fn hash_in_urdf(text: &str) -> Option<String> {
    text.lines().find_map(|l| {
        let rest = l.trim().strip_prefix("<!--")?.trim();
        let rest = rest.strip_prefix(HASH_COMMENT)?;
        let hash = rest.trim().strip_suffix("-->")?.trim();
        (!hash.is_empty() && !hash.contains(char::is_whitespace)).then(|| hash.to_owned())
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use std::io::Write as _;
    use std::net::TcpListener;

    fn perturbed() -> KinematicsInfo {
        let mut k = KinematicsInfo::UR10_NOMINAL;
        k.checksums = [1, 2, 3, 0xdead_beef, 5, u32::MAX];
        k.theta[1] = 1.5e-3;
        k.a[2] -= 7e-4;
        k.d[3] += 2e-4;
        k.alpha[4] += -3e-4;
        k.calibration_status = 2;
        k
    }

    fn version() -> VersionMessage {
        VersionMessage {
            project: "URControl".into(),
            major: 5,
            minor: 11,
            bugfix: 0,
            build: 108_249,
            build_date: "01-01-2023, 12:00:00".into(),
        }
    }

    fn state_of(k: &KinematicsInfo) -> Vec<u8> {
        let body = k.encode_body();
        robot_state(&[(0, &[7u8; 42]), (KINEMATICS_INFO, &body), (99, &[])])
    }

    #[test]
    fn layout_is_the_client_librarys() {
        let k = perturbed();
        let body = k.encode_body();
        assert_eq!(body.len(), 220);
        // checksums first, big-endian; then theta, a, d, alpha; status last.
        assert_eq!(&body[12..16], &0xdead_beef_u32.to_be_bytes());
        assert_eq!(&body[24 + 8..24 + 16], &1.5e-3_f64.to_be_bytes());
        assert_eq!(&body[24 + 48 + 16..24 + 48 + 24], &k.a[2].to_be_bytes());
        assert_eq!(&body[216..220], &2u32.to_be_bytes());
        let pkg = state_of(&k);
        assert_eq!(&pkg[..4], &(pkg.len() as i32).to_be_bytes());
        assert_eq!(pkg[4], ROBOT_STATE);
        // The kinematics sub-package: length 225 (header included), type 5.
        let at = 5 + 5 + 42;
        assert_eq!(&pkg[at..at + 4], &225u32.to_be_bytes());
        assert_eq!(pkg[at + 4], KINEMATICS_INFO);
    }

    #[test]
    fn round_trips_and_skips_other_sub_packages() {
        let k = perturbed();
        assert_eq!(
            parse_package(&state_of(&k)).unwrap(),
            Package::RobotState {
                kinematics: Some(k),
                skipped: 2
            }
        );
        assert_eq!(
            parse_package(&version().encode(17)).unwrap(),
            Package::Version(version())
        );
        // A longer kinematics sub-package (fields a newer software added)
        // reads its known fields.
        let mut long = k.encode_body();
        long.extend_from_slice(&[1, 2, 3]);
        let pkg = robot_state(&[(KINEMATICS_INFO, &long)]);
        assert!(matches!(
            parse_package(&pkg).unwrap(),
            Package::RobotState { kinematics: Some(x), skipped: 0 } if x == k
        ));
        // Another robot message and another package type are reported as such.
        let mut text = version().encode(0);
        text[5 + 9] = 0;
        assert_eq!(
            parse_package(&text).unwrap(),
            Package::Other {
                ptype: ROBOT_MESSAGE,
                message_type: Some(0)
            }
        );
        assert_eq!(
            parse_package(&package(25, &[1, 2])).unwrap(),
            Package::Other {
                ptype: 25,
                message_type: None
            }
        );
    }

    #[test]
    fn every_truncation_and_corruption_is_an_error() {
        let k = perturbed();
        let pkg = state_of(&k);
        // Cut anywhere and with the length field fixed to the cut: never a
        // panic, never a kinematics info before its sub-package is whole
        // (it ends at byte 5 + 47 + 225).
        let whole = 5 + 47 + 225;
        for cut in 0..pkg.len() {
            assert!(parse_package(&pkg[..cut]).is_err(), "cut {cut}");
            let mut fixed = pkg[..cut].to_vec();
            if cut >= 5 {
                fixed[..4].copy_from_slice(&(cut as i32).to_be_bytes());
                match parse_package(&fixed) {
                    Err(_) => {}
                    Ok(Package::RobotState { kinematics, .. }) => {
                        let want = (cut >= whole).then_some(k);
                        assert_eq!(kinematics, want, "cut {cut}");
                    }
                    Ok(p) => panic!("cut {cut}: {p:?}"),
                }
            }
        }
        // A short kinematics sub-package.
        let short = robot_state(&[(KINEMATICS_INFO, &k.encode_body()[..200])]);
        assert_eq!(
            parse_package(&short),
            Err(PrimaryError::KinematicsLength { got: 200 })
        );
        // A sub-package length running past the package, or below its header.
        for bad_len in [226u32, 4, 0, u32::MAX] {
            let mut p = robot_state(&[(KINEMATICS_INFO, &k.encode_body())]);
            p[5..9].copy_from_slice(&bad_len.to_be_bytes());
            assert!(
                matches!(
                    parse_package(&p),
                    Err(PrimaryError::SubPackageLength { sub_type: 5, .. })
                ),
                "length {bad_len}"
            );
        }
        // Package length fields that are negative, tiny or huge.
        for len in [-1i32, 0, 4, (MAX_PACKAGE + 1) as i32] {
            assert!(package_length(len.to_be_bytes()).is_err(), "{len}");
        }
        // A NaN DH value is named.
        let mut nan = k;
        nan.d[3] = f64::NAN;
        let p = robot_state(&[(KINEMATICS_INFO, &nan.encode_body())]);
        assert!(matches!(
            parse_package(&p),
            Err(PrimaryError::NonFinite {
                field: "d",
                joint: 4,
                ..
            })
        ));
    }

    #[test]
    fn the_hash_tells_calibrations_apart() {
        let k = perturbed();
        let h = k.hash();
        assert!(h.starts_with("calib_") && h.len() == 22, "{h}");
        assert_eq!(h, perturbed().hash());
        assert_ne!(h, KinematicsInfo::UR10_NOMINAL.hash());
        // One ulp of one value changes it; checksums and status do not.
        let mut k2 = k;
        k2.alpha[5] = f64::from_bits(k2.alpha[5].to_bits() + 1);
        assert_ne!(k2.hash(), h);
        let mut k3 = k;
        k3.checksums = [0; 6];
        k3.calibration_status = 0;
        assert_eq!(k3.hash(), h);
        // The comment a calibrated URDF carries.
        let urdf = format!("<?xml version=\"1.0\"?>\n<!-- {HASH_COMMENT} {h} -->\n<robot/>");
        assert_eq!(hash_in_urdf(&urdf), Some(h));
        assert_eq!(hash_in_urdf("<robot/>"), None);
        // The bundled UR10 records the nominal model's hash.
        assert_eq!(
            hash_in_urdf(include_str!("../../../codegen/robots/ur10.urdf")),
            Some(KinematicsInfo::UR10_NOMINAL.hash())
        );
    }

    fn serve(bytes: Vec<u8>, then_close: bool) -> SocketAddr {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = l.local_addr().unwrap();
        std::thread::spawn(move || {
            let (mut s, _) = l.accept().unwrap();
            let _ = s.write_all(&bytes);
            if !then_close {
                std::thread::sleep(Duration::from_secs(2));
            }
        });
        addr
    }

    #[test]
    fn the_client_reads_and_reports_clear_errors() {
        let k = perturbed();
        // Version, an unrelated state, then one with the kinematics info,
        // delivered in one stream.
        let mut bytes = version().encode(0);
        bytes.extend(robot_state(&[(0, &[0u8; 10])]));
        bytes.extend(state_of(&k));
        let c = read_kinematics(serve(bytes, false), Duration::from_secs(1)).unwrap();
        assert_eq!(c.kinematics, k);
        assert_eq!(c.version, Some(version()));
        assert_eq!(c.packages, 3);
        // Only a version message: a timeout naming what was awaited.
        let e = read_kinematics(
            serve(version().encode(0), false),
            Duration::from_millis(300),
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                UrError::Timeout {
                    service: Service::Primary,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("kinematics info"), "{e}");
        // The peer closes mid-package.
        let mut cut = state_of(&k);
        cut.truncate(100);
        let e = read_kinematics(serve(cut, true), Duration::from_secs(1)).unwrap_err();
        assert!(matches!(e, UrError::ConnectionClosed { .. }), "{e}");
        // A corrupt length field.
        let e = read_kinematics(serve(vec![0xff; 16], false), Duration::from_secs(1)).unwrap_err();
        assert!(
            matches!(
                e,
                UrError::Primary {
                    source: PrimaryError::PackageLength { length: -1 },
                    ..
                }
            ),
            "{e}"
        );
    }
}
