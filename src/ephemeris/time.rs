//! Calendar epochs as they appear in ephemeris files, and time-scale names.
//!
//! Absolute time is a [`hifitime::Epoch`] with its time scale explicit. Epoch text is parsed
//! here (not by hifitime's general parser) so that every accepted form is documented and every
//! rejected one gets a precise message:
//!
//! - calendar: `YYYY-MM-DDThh:mm:ss[.fffffffff]`
//! - day of year: `YYYY-DDDThh:mm:ss[.fffffffff]` (CCSDS, e.g. `2022-042T12:00:00.000`)
//! - either, followed by `Z` (UTC) when the caller allows a suffix.
//!
//! Seconds keep up to nine decimals (1 ns); more digits are an error rather than being
//! silently rounded.

use hifitime::{Duration, Epoch, TimeScale};

/// A broken-down calendar time, seconds split into whole seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CalendarTime {
    pub year: i32,
    pub month: u8,
    pub day: u8,
    pub hour: u8,
    pub minute: u8,
    pub second: u8,
    pub nanos: u32,
}

impl CalendarTime {
    /// The epoch in the given scale, or `None` for an impossible date.
    pub fn to_epoch(self, scale: TimeScale) -> Option<Epoch> {
        if self.second == 60 {
            // A leap second label (23:59:60) is only meaningful in UTC.
            if scale != TimeScale::UTC || self.hour != 23 || self.minute != 59 {
                return None;
            }
            // hifitime's UTC cannot hold an instant inside a leap second, so it is returned
            // in TAI (the same instant); offsets are computed in TAI anyway.
            let e = Epoch::maybe_from_gregorian(
                self.year, self.month, self.day, 23, 59, 59, self.nanos, scale,
            )
            .ok()?;
            return Some(e.to_time_scale(TimeScale::TAI) + Duration::from_seconds(1.0));
        }
        Epoch::maybe_from_gregorian(
            self.year,
            self.month,
            self.day,
            self.hour,
            self.minute,
            self.second,
            self.nanos,
            scale,
        )
        .ok()
    }
}

fn digits(s: &[u8]) -> Option<u32> {
    if s.is_empty() || !s.iter().all(u8::is_ascii_digit) {
        return None;
    }
    s.iter().try_fold(0u32, |acc, &b| {
        acc.checked_mul(10)?.checked_add(u32::from(b - b'0'))
    })
}

fn is_leap(year: i32) -> bool {
    (year % 4 == 0 && year % 100 != 0) || year % 400 == 0
}

/// Month and day of a 1-based day of year.
fn month_day(year: i32, doy: u32) -> Option<(u8, u8)> {
    let lengths = [
        31,
        if is_leap(year) { 29 } else { 28 },
        31,
        30,
        31,
        30,
        31,
        31,
        30,
        31,
        30,
        31,
    ];
    let mut d = doy;
    if d == 0 {
        return None;
    }
    for (m, &len) in lengths.iter().enumerate() {
        if d <= len {
            return Some((m as u8 + 1, d as u8));
        }
        d -= len;
    }
    None
}

/// Parses `seconds[.fraction]` into whole seconds and nanoseconds.
fn seconds(s: &[u8]) -> Option<(u8, u32)> {
    let (whole, frac) = match s.iter().position(|&b| b == b'.') {
        Some(p) => (&s[..p], &s[p + 1..]),
        None => (s, &b""[..]),
    };
    if whole.len() != 2 || frac.len() > 9 {
        return None;
    }
    let w = digits(whole)?;
    if w > 60 {
        return None;
    }
    let mut nanos = 0u32;
    if !frac.is_empty() {
        nanos = digits(frac)?;
        for _ in frac.len()..9 {
            nanos *= 10;
        }
    }
    Some((w as u8, nanos))
}

/// Parses a CCSDS/ISO epoch without time scale. Returns the calendar time and whether a
/// trailing `Z` was present.
pub fn parse_calendar(text: &str) -> Option<(CalendarTime, bool)> {
    let b = text.trim().as_bytes();
    let (b, zulu) = match b.last() {
        Some(b'Z') | Some(b'z') => (&b[..b.len() - 1], true),
        _ => (b, false),
    };
    let t = b.iter().position(|&c| c == b'T' || c == b't')?;
    let (date, time) = (&b[..t], &b[t + 1..]);
    let dash = date.iter().position(|&c| c == b'-')?;
    let year = digits(&date[..dash])? as i32;
    if dash != 4 {
        return None;
    }
    let rest = &date[dash + 1..];
    let (month, day) = if rest.len() == 3 {
        month_day(year, digits(rest)?)?
    } else if rest.len() == 5 && rest[2] == b'-' {
        let m = digits(&rest[..2])?;
        let d = digits(&rest[3..])?;
        if !(1..=12).contains(&m) || !(1..=31).contains(&d) {
            return None;
        }
        (m as u8, d as u8)
    } else {
        return None;
    };
    if time.len() < 8 || time[2] != b':' || time[5] != b':' {
        return None;
    }
    let hour = digits(&time[..2])?;
    let minute = digits(&time[3..5])?;
    if hour > 23 || minute > 59 {
        return None;
    }
    let (second, nanos) = seconds(&time[6..])?;
    Some((
        CalendarTime {
            year,
            month,
            day,
            hour: hour as u8,
            minute: minute as u8,
            second,
            nanos,
        },
        zulu,
    ))
}

/// [`parse_calendar`] then [`CalendarTime::to_epoch`] in `scale`, where seconds may carry
/// more than nine decimals: they are rounded to the nanosecond (half up). Returns the epoch,
/// whether a trailing `Z` was present, and whether digits were rounded away (for a warning).
pub fn parse_calendar_rounded(text: &str, scale: TimeScale) -> Option<(Epoch, bool, bool)> {
    let t = text.trim();
    let body = t.strip_suffix(['Z', 'z']).unwrap_or(t);
    if let Some(dot) = body.rfind('.') {
        let frac = &body.as_bytes()[dot + 1..];
        if frac.len() > 9 && frac.iter().all(u8::is_ascii_digit) {
            let (cal, _) = parse_calendar(&body[..dot + 10])?;
            let epoch = cal.to_epoch(scale)?;
            let epoch = if frac[9] >= b'5' {
                add_ns(epoch, 1)
            } else {
                epoch
            };
            return Some((epoch, body.len() != t.len(), true));
        }
    }
    let (cal, zulu) = parse_calendar(t)?;
    Some((cal.to_epoch(scale)?, zulu, false))
}

/// An epoch with its time scale as users write it: `2024-03-01T12:00:00.000 UTC` (any name of
/// [`scale_from_name`]) or `2024-03-01T12:00:00Z` for UTC.
pub fn parse_epoch_with_scale(text: &str) -> Option<Epoch> {
    parse_epoch_and_scale(text).map(|(e, _)| e)
}

/// As [`parse_epoch_with_scale`], with the scale the text declares (a leap-second instant
/// comes back in TAI, see [`CalendarTime::to_epoch`], but keeps its declared scale here).
pub fn parse_epoch_and_scale(text: &str) -> Option<(Epoch, TimeScale)> {
    let t = text.trim();
    if let Some((cal, zulu)) = parse_calendar(t) {
        if zulu {
            return cal.to_epoch(TimeScale::UTC).map(|e| (e, TimeScale::UTC));
        }
        return None;
    }
    let (date, scale) = t.rsplit_once(char::is_whitespace)?;
    let scale = scale_from_name(scale)?;
    let (cal, zulu) = parse_calendar(date)?;
    if zulu {
        return None;
    }
    cal.to_epoch(scale).map(|e| (e, scale))
}

/// The time scales kappa reads, by the names files use (CCSDS TIME_SYSTEM, SP3 `%c`, CSV).
///
/// `GLO` (GLONASS system time) is UTC(SU) + 3 h and is not supported as a scale of its own;
/// UT1, TCB, TCG, MET and spacecraft clocks are rejected with a message.
pub fn scale_from_name(name: &str) -> Option<TimeScale> {
    match name.trim().to_ascii_uppercase().as_str() {
        "UTC" | "Z" => Some(TimeScale::UTC),
        "TAI" => Some(TimeScale::TAI),
        "TT" | "TDT" => Some(TimeScale::TT),
        "TDB" => Some(TimeScale::TDB),
        "GPS" | "GPST" => Some(TimeScale::GPST),
        "GAL" | "GST" => Some(TimeScale::GST),
        "BDT" | "BDS" => Some(TimeScale::BDT),
        "QZS" | "QZSST" => Some(TimeScale::QZSST),
        _ => None,
    }
}

/// Names accepted by [`scale_from_name`], for messages.
pub const SCALE_NAMES: &str = "UTC, TAI, TT, TDB, GPS, GST (GAL), BDT, QZSST";

/// The name kappa writes for a scale (CCSDS spelling where one exists).
pub fn scale_name(scale: TimeScale) -> &'static str {
    match scale {
        TimeScale::UTC => "UTC",
        TimeScale::TAI => "TAI",
        TimeScale::TT => "TT",
        TimeScale::TDB => "TDB",
        TimeScale::ET => "ET",
        TimeScale::GPST => "GPS",
        TimeScale::GST => "GST",
        TimeScale::BDT => "BDT",
        TimeScale::QZSST => "QZSST",
        _ => "TAI",
    }
}

/// An epoch as reports write it: the calendar in its own scale with at least millisecond
/// digits, then the scale, e.g. `2024-03-01T01:37:18.000 UTC`.
pub fn format_epoch(epoch: Epoch) -> String {
    format!(
        "{} {}",
        format_calendar(epoch, 3),
        scale_name(epoch.time_scale)
    )
}

/// Formats an epoch in its own scale as `YYYY-MM-DDThh:mm:ss.fffffffff`, trimming trailing
/// zeros of the fraction but keeping at least `min_decimals` digits. The text parses back
/// to the same epoch to the nanosecond.
pub fn format_calendar(epoch: Epoch, min_decimals: usize) -> String {
    let (y, mo, d, h, mi, s, ns) = epoch.to_gregorian(epoch.time_scale);
    let mut frac = format!("{ns:09}");
    while frac.len() > min_decimals && frac.ends_with('0') {
        frac.pop();
    }
    if frac.is_empty() {
        format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}")
    } else {
        format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{frac}")
    }
}

/// Parses a decimal number of seconds into integer nanoseconds exactly (no binary rounding
/// for plain decimals up to nine fraction digits). Exponent forms go through `f64`.
pub fn parse_seconds_ns(text: &[u8]) -> Option<i64> {
    let t = trim_ascii(text);
    let (ns, used) = parse_seconds_prefix(t)?;
    if used == t.len() {
        return Some(ns);
    }
    if t[used] == b'e' || t[used] == b'E' {
        let v: f64 = fast_float2::parse(t).ok()?;
        if !v.is_finite() || v.abs() > 9.2e9 {
            return None;
        }
        return Some((v * 1e9).round() as i64);
    }
    None
}

/// The plain decimal (optional sign, digits, optional '.' and fraction digits) at the start
/// of `t`, as integer nanoseconds, and the bytes it used; `None` without a digit or on
/// overflow. Nine fraction digits are kept, the tenth rounds half up, and further ones are
/// read and dropped. The caller decides what may follow (an exponent, a delimiter).
#[inline]
pub fn parse_seconds_prefix(t: &[u8]) -> Option<(i64, usize)> {
    let (neg, mut k) = match t.first() {
        Some(b'-') => (true, 1),
        Some(b'+') => (false, 1),
        _ => (false, 0),
    };
    let mut ns: i64 = 0;
    let mut digits = 0usize;
    while k < t.len() && t[k].is_ascii_digit() {
        ns = ns.checked_mul(10)?.checked_add(i64::from(t[k] - b'0'))?;
        k += 1;
        digits += 1;
    }
    ns = ns.checked_mul(1_000_000_000)?;
    if k < t.len() && t[k] == b'.' {
        k += 1;
        let mut scale = 100_000_000i64;
        let mut i = 0usize;
        while k < t.len() && t[k].is_ascii_digit() {
            let d = i64::from(t[k] - b'0');
            if i < 9 {
                ns += d * scale;
                scale /= 10;
            } else if i == 9 && d >= 5 {
                ns += 1;
            }
            i += 1;
            k += 1;
            digits += 1;
        }
    }
    if digits == 0 {
        return None;
    }
    Some((if neg { -ns } else { ns }, k))
}

/// Formats integer nanoseconds as decimal seconds, exactly, with no trailing zeros.
pub fn format_seconds_ns(ns: i64) -> String {
    let neg = ns < 0;
    let a = ns.unsigned_abs();
    let whole = a / 1_000_000_000;
    let frac = a % 1_000_000_000;
    let mut s = if neg {
        String::from("-")
    } else {
        String::new()
    };
    s.push_str(&whole.to_string());
    if frac != 0 {
        let mut f = format!("{frac:09}");
        while f.ends_with('0') {
            f.pop();
        }
        s.push('.');
        s.push_str(&f);
    }
    s
}

/// ASCII whitespace trimmed from both ends.
pub fn trim_ascii(b: &[u8]) -> &[u8] {
    let start = b
        .iter()
        .position(|c| !c.is_ascii_whitespace())
        .unwrap_or(b.len());
    let end = b
        .iter()
        .rposition(|c| !c.is_ascii_whitespace())
        .map_or(start, |p| p + 1);
    &b[start..end]
}

/// The scale in which elapsed time is counted for epochs of scale `s`: the scale itself,
/// except UTC, which is counted in TAI.
///
/// hifitime subtracts epochs in the left operand's own scale; in UTC that scale skips leap
/// seconds (2007-04-05 minus 2000-01-01 comes out one second short), so UTC epochs are moved
/// to TAI first and leap seconds inside an arc count as the SI seconds they are. TDB (and
/// ET) epochs are counted in TDB itself: that is the argument of dynamical ephemerides, and
/// hifitime's TDB <-> TAI conversion is not exact to the nanosecond.
pub fn counting_scale(s: TimeScale) -> TimeScale {
    if s == TimeScale::UTC {
        TimeScale::TAI
    } else {
        s
    }
}

/// Elapsed nanoseconds from `origin` to `epoch` in `origin`'s counting scale
/// ([`counting_scale`]).
pub fn offset_ns(origin: Epoch, epoch: Epoch) -> Option<i64> {
    i64::try_from(elapsed(origin, epoch).total_nanoseconds()).ok()
}

/// Elapsed duration from `from` to `to` in `from`'s counting scale ([`counting_scale`]).
pub fn elapsed(from: Epoch, to: Epoch) -> Duration {
    let sc = counting_scale(from.time_scale);
    to.to_time_scale(sc) - from.to_time_scale(sc)
}

/// The epoch `ns` elapsed nanoseconds (in `origin`'s counting scale) after `origin`, in
/// `origin`'s time scale.
pub fn add_ns(origin: Epoch, ns: i64) -> Epoch {
    let sc = counting_scale(origin.time_scale);
    (origin.to_time_scale(sc) + Duration::from_total_nanoseconds(i128::from(ns)))
        .to_time_scale(origin.time_scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calendar_and_day_of_year_agree() {
        let (a, za) = parse_calendar("2022-042T12:00:00.000Z").unwrap();
        let (b, zb) = parse_calendar("2022-02-11T12:00:00").unwrap();
        assert!(za && !zb);
        assert_eq!(a, b);
        let (c, _) = parse_calendar("2024-366T00:00:00").unwrap();
        assert_eq!((c.month, c.day), (12, 31));
        assert!(parse_calendar("2023-366T00:00:00").is_none());
    }

    #[test]
    fn fractions_to_nanoseconds() {
        let (c, _) = parse_calendar("1996-12-18T12:00:00.331").unwrap();
        assert_eq!(c.nanos, 331_000_000);
        let (c, _) = parse_calendar("1996-12-18T12:00:07.123456789").unwrap();
        assert_eq!((c.second, c.nanos), (7, 123_456_789));
        assert!(parse_calendar("1996-12-18T12:00:07.1234567891").is_none());
        assert!(parse_calendar("1996-13-18T12:00:07").is_none());
        assert!(parse_calendar("1996-12-18 12:00:07").is_none());
    }

    #[test]
    fn more_than_nine_decimals_round_to_the_nanosecond() {
        let exact = |t: &str| parse_calendar_rounded(t, TimeScale::TAI).unwrap();
        let (e, z, r) = exact("2020-06-24T23:59:59.9999999996Z");
        assert!(z && r);
        assert_eq!(e, exact("2020-06-25T00:00:00").0);
        let (e, _, r) = exact("2020-06-24T12:00:00.1234567894");
        assert!(r);
        assert_eq!(e, exact("2020-06-24T12:00:00.123456789").0);
        assert!(!exact("2020-06-24T12:00:00.123456789").2);
        assert!(parse_calendar_rounded("2020-06-24T12:00:00.12345678x4", TimeScale::TAI).is_none());
    }

    #[test]
    fn format_parses_back() {
        let (c, _) = parse_calendar("2020-06-24T23:45:00.000000001").unwrap();
        let e = c.to_epoch(TimeScale::GPST).unwrap();
        let s = format_calendar(e, 3);
        assert_eq!(s, "2020-06-24T23:45:00.000000001");
        let (c2, _) = parse_calendar(&s).unwrap();
        assert_eq!(c2.to_epoch(TimeScale::GPST).unwrap(), e);
    }

    #[test]
    fn seconds_exact() {
        assert_eq!(
            parse_seconds_ns(b"9999990.123456789"),
            Some(9_999_990_123_456_789)
        );
        assert_eq!(parse_seconds_ns(b" -0.5 "), Some(-500_000_000));
        assert_eq!(parse_seconds_ns(b"1.5e3"), Some(1_500_000_000_000));
        assert_eq!(parse_seconds_ns(b"12."), Some(12_000_000_000));
        assert_eq!(parse_seconds_ns(b"abc"), None);
        assert_eq!(parse_seconds_ns(b"nan"), None);
        assert_eq!(
            format_seconds_ns(9_999_990_123_456_789),
            "9999990.123456789"
        );
        assert_eq!(format_seconds_ns(-500_000_000), "-0.5");
        assert_eq!(format_seconds_ns(60_000_000_000), "60");
    }

    #[test]
    fn leap_second_label() {
        let (c, _) = parse_calendar("2016-12-31T23:59:60.5").unwrap();
        let e = c.to_epoch(TimeScale::UTC).unwrap();
        let (c2, _) = parse_calendar("2017-01-01T00:00:00").unwrap();
        let e2 = c2.to_epoch(TimeScale::UTC).unwrap();
        assert_eq!(offset_ns(e, e2), Some(500_000_000));
        // Elapsed time across the 2016 leap second: 23:59:59 to 00:00:00 is two SI seconds.
        let (c3, _) = parse_calendar("2016-12-31T23:59:59").unwrap();
        assert_eq!(
            offset_ns(c3.to_epoch(TimeScale::UTC).unwrap(), e2),
            Some(2_000_000_000)
        );
    }

    #[test]
    fn elapsed_time_counts_leap_seconds() {
        // 2000-01-01 to 2007-04-05, both 12:00 UTC: 2651 days and the 2005 leap second.
        let a = Epoch::from_gregorian(2000, 1, 1, 12, 0, 0, 0, TimeScale::UTC);
        let b = Epoch::from_gregorian(2007, 4, 5, 12, 0, 0, 0, TimeScale::UTC);
        assert_eq!(offset_ns(a, b), Some((2651 * 86_400 + 1) * 1_000_000_000));
        assert_eq!(add_ns(a, (2651 * 86_400 + 1) * 1_000_000_000), b);
    }
}
