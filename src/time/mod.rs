//! Calendar epochs as they appear in ephemeris files, time-scale names, and UTC.
//!
//! Absolute time is a [`hifitime::Epoch`] with its time scale explicit. Epoch text is parsed
//! here (not by hifitime's general parser) so that every accepted form is documented and every
//! rejected one gets a precise message:
//!
//! - calendar: `YYYY-MM-DDThh:mm:ss[.fff...]`
//! - day of year: `YYYY-DDDThh:mm:ss[.fff...]` (CCSDS, e.g. `2022-042T12:00:00.000`)
//! - either, followed by `Z` (UTC) when the caller allows a suffix.
//!
//! Seconds take any number of decimals. Epochs are held to the nanosecond, so a fraction with
//! more than nine digits is rounded to the nearest nanosecond, ties to even, and the parse
//! says so ([`EpochText::rounded`], [`ParsedEpoch::rounded`]) so that a reader can warn once
//! per file ([`RoundingTally`]).
//!
//! # UTC and leap seconds
//!
//! hifitime's UTC is a count of calendar seconds (labels) that skips leap seconds. Two
//! consequences, both handled here with kappa's own table of TAI-UTC ([`LEAP_SECONDS`]):
//!
//! - hifitime converts TAI to UTC by looking its leap-second table up with the TAI count,
//!   whose steps are dated by UTC labels, so an instant in the TAI-UTC seconds (36 or 37)
//!   before each leap second comes out one second early (2016-12-31T23:59:50 UTC became
//!   23:59:49); its UTC to TAI looks up by label but in `f64` seconds, which puts the last
//!   half microsecond before each step one second late. [`in_scale`], [`to_tai`],
//!   [`add_ns`], [`elapsed`] and the formatters convert with kappa's table instead, in
//!   integer nanoseconds. Code that converts a UTC epoch with hifitime's `to_time_scale`
//!   keeps that half-microsecond defect; [`to_tai`] first avoids it.
//! - a UTC [`Epoch`] cannot hold an instant inside a leap second (`23:59:60.x`): every UTC
//!   count maps to an instant outside it. Such an instant is carried as a TAI epoch (the same
//!   instant), and [`format_calendar_in`] writes it as `23:59:60.x` in UTC. An ephemeris'
//!   origin, which also names its scale, is always representable ([`origin_in`]).
//!
//! UTC before 1972 (when TAI-UTC was not a whole number of seconds) is not modelled: like
//! hifitime's IERS-only table, kappa takes TAI-UTC = 0 then.

use hifitime::{Duration, Epoch, TimeScale};

/// TAI-UTC in whole seconds from 00:00 UTC on the first day of the given month, 1972 to
/// today: `(year, month, TAI-UTC s)`. Source: IERS Bulletin C (the table of TAI-UTC kept by
/// the IERS Earth Orientation Centre, <https://hpiers.obspm.fr/iers/bul/bulc/Leap_Second.dat>);
/// the last step, to 37 s on 2017-01-01, was announced in Bulletin C 52 (July 2016), and no
/// leap second has been announced since. Every step but the first (1972-01-01, when UTC
/// became TAI minus a whole number of seconds) is a positive leap second, labelled
/// `23:59:60` on the last day of the month before. A new leap second must be added here.
pub const LEAP_SECONDS: [(i32, u8, i64); 28] = [
    (1972, 1, 10),
    (1972, 7, 11),
    (1973, 1, 12),
    (1974, 1, 13),
    (1975, 1, 14),
    (1976, 1, 15),
    (1977, 1, 16),
    (1978, 1, 17),
    (1979, 1, 18),
    (1980, 1, 19),
    (1981, 7, 20),
    (1982, 7, 21),
    (1983, 7, 22),
    (1985, 7, 23),
    (1988, 1, 24),
    (1990, 1, 25),
    (1991, 1, 26),
    (1992, 7, 27),
    (1993, 7, 28),
    (1994, 7, 29),
    (1996, 1, 30),
    (1997, 7, 31),
    (1999, 1, 32),
    (2006, 1, 33),
    (2009, 1, 34),
    (2012, 7, 35),
    (2015, 7, 36),
    (2017, 1, 37),
];

const NS_PER_S: i128 = 1_000_000_000;

/// Days from 1970-01-01 to a Gregorian date (proleptic), by the civil-calendar day count: the
/// year is taken to start on 1 March so that the leap day comes last, and 400-year eras of
/// 146 097 days are counted first.
const fn days_from_civil(year: i64, month: i64, day: i64) -> i64 {
    let y = if month <= 2 { year - 1 } else { year };
    let era = if y >= 0 { y } else { y - 399 } / 400;
    let year_of_era = y - era * 400;
    let month_from_march = (month + 9) % 12;
    let day_of_year = (153 * month_from_march + 2) / 5 + day - 1;
    let day_of_era = year_of_era * 365 + year_of_era / 4 - year_of_era / 100 + day_of_year;
    era * 146_097 + day_of_era - 719_468
}

/// Days from 1900-01-01 (hifitime's UTC and TAI reference) to 1970-01-01.
const J1900_TO_UNIX_DAYS: i64 = 25_567;

/// The steps of [`LEAP_SECONDS`] as (UTC label of the step in seconds from 1900-01-01, the
/// label count hifitime's UTC uses; TAI-UTC after it; TAI-UTC before it).
const STEPS: [(i64, i64, i64); 28] = {
    let mut out = [(0i64, 0i64, 0i64); 28];
    let mut k = 0;
    while k < 28 {
        let (y, m, dat) = LEAP_SECONDS[k];
        let days = days_from_civil(y as i64, m as i64, 1) + J1900_TO_UNIX_DAYS;
        // 1972-01-01 is where the table starts, not a leap second.
        let before = if k == 0 { dat } else { LEAP_SECONDS[k - 1].2 };
        out[k] = (days * 86_400, dat, before);
        k += 1;
    }
    out
};

/// Where an instant (TAI nanoseconds from 1900-01-01) falls on the UTC clock: the label count
/// in nanoseconds and whether it is inside a leap second (the label is then that of
/// `23:59:59` with the same fraction, one second before the label the text shows).
/// `None` before 1972-01-01T00:00:00 UTC.
fn utc_label_ns(tai_ns: i128) -> Option<(i128, bool)> {
    for &(label_s, after, before) in STEPS.iter().rev() {
        let label = i128::from(label_s) * NS_PER_S;
        if tai_ns >= label + i128::from(after) * NS_PER_S {
            return Some((tai_ns - i128::from(after) * NS_PER_S, false));
        }
        if tai_ns >= label + i128::from(before) * NS_PER_S {
            return Some((tai_ns - i128::from(before) * NS_PER_S - NS_PER_S, true));
        }
    }
    None
}

/// TAI-UTC in seconds for a UTC label count (nanoseconds from 1900-01-01): the value of the
/// last step at or before the label; 0 before 1972 (module docs).
fn tai_minus_utc_of_label(label_ns: i128) -> i128 {
    STEPS
        .iter()
        .rev()
        .find(|&&(label_s, _, _)| label_ns >= i128::from(label_s) * NS_PER_S)
        .map_or(0, |&(_, after, _)| i128::from(after))
}

/// An instant as TAI nanoseconds from 1900-01-01. UTC goes through kappa's table: hifitime's
/// UTC -> TAI compares the count with its table in `f64` seconds, which puts the last half
/// microsecond before each step on the wrong side of it.
fn tai_ns(epoch: Epoch) -> i128 {
    if epoch.time_scale == TimeScale::UTC {
        let label = epoch.duration.total_nanoseconds();
        return label + tai_minus_utc_of_label(label) * NS_PER_S;
    }
    epoch
        .to_time_scale(TimeScale::TAI)
        .duration
        .total_nanoseconds()
}

/// The instant as a TAI epoch; UTC through kappa's table ([`LEAP_SECONDS`]), which is exact
/// to the nanosecond up to each step (see `tai_ns`).
pub fn to_tai(epoch: Epoch) -> Epoch {
    if epoch.time_scale == TimeScale::TAI {
        return epoch;
    }
    Epoch::from_duration(
        Duration::from_total_nanoseconds(tai_ns(epoch)),
        TimeScale::TAI,
    )
}

/// The instant as an epoch of `scale`, where `scale` is a counting scale
/// ([`counting_scale`]): TAI through [`to_tai`], others through hifitime.
fn to_counting(epoch: Epoch, scale: TimeScale) -> Epoch {
    if scale == TimeScale::TAI {
        to_tai(epoch)
    } else {
        epoch.to_time_scale(scale)
    }
}

/// TAI-UTC in whole seconds at an instant, from [`LEAP_SECONDS`]; inside a leap second, the
/// value before it. `None` before 1972-01-01T00:00:00 UTC.
///
/// hifitime's `Epoch::leap_seconds` is one second high in the TAI-UTC seconds before each
/// leap second (see the module docs); this is the value to use for UT1 ~ UTC and the like.
pub fn tai_minus_utc_s(instant: Epoch) -> Option<i64> {
    let t = tai_ns(instant);
    utc_label_ns(t).map(|(label, leap)| {
        let d = (t - label) / NS_PER_S;
        (if leap { d - 1 } else { d }) as i64
    })
}

/// True when the instant lies inside a UTC leap second (`23:59:60.x` UTC).
pub fn is_leap_second(instant: Epoch) -> bool {
    utc_label_ns(tai_ns(instant)).is_some_and(|(_, leap)| leap)
}

/// True when `23:59:60` of this date is a leap second (the day before a step of
/// [`LEAP_SECONDS`] other than the first).
fn leap_second_day(year: i32, month: u8, day: u8) -> bool {
    let (ny, nm) = if month == 12 {
        (year + 1, 1)
    } else {
        (year, month + 1)
    };
    day == days_in_month(year, month)
        && LEAP_SECONDS[1..]
            .iter()
            .any(|&(y, m, _)| y == ny && m == nm)
}

/// The instant as an epoch of `scale`. For UTC the conversion uses kappa's table
/// ([`LEAP_SECONDS`]); an instant inside a leap second cannot be a UTC epoch and comes back
/// as the same instant in TAI. Other scales convert with hifitime.
pub fn in_scale(instant: Epoch, scale: TimeScale) -> Epoch {
    if instant.time_scale == scale {
        return instant;
    }
    if scale == TimeScale::TAI {
        return to_tai(instant);
    }
    if scale != TimeScale::UTC {
        return to_tai(instant).to_time_scale(scale);
    }
    let t = tai_ns(instant);
    match utc_label_ns(t) {
        Some((_, true)) => to_tai(instant),
        Some((label, false)) => {
            Epoch::from_duration(Duration::from_total_nanoseconds(label), TimeScale::UTC)
        }
        // Before 1972: TAI-UTC taken as 0 (module docs).
        None => Epoch::from_duration(Duration::from_total_nanoseconds(t), TimeScale::UTC),
    }
}

/// An epoch of `scale` at or before `instant` that `scale` can represent, and the
/// nanoseconds from it to `instant`: the instant itself and 0, except for an instant inside a
/// UTC leap second, where it is the UTC epoch one second earlier (`23:59:59.x`) and 1e9. Used
/// for an ephemeris' origin, whose time scale is the ephemeris' scale.
pub fn origin_in(instant: Epoch, scale: TimeScale) -> (Epoch, i64) {
    let e = in_scale(instant, scale);
    if e.time_scale == scale {
        return (e, 0);
    }
    let before = in_scale(
        to_tai(instant) - Duration::from_total_nanoseconds(NS_PER_S),
        scale,
    );
    (before, 1_000_000_000)
}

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
    /// The epoch in the given scale, or `None` for an impossible date. `23:59:60` is accepted
    /// only in UTC on the days that end with a leap second ([`LEAP_SECONDS`]); that instant
    /// comes back in TAI (see the module docs).
    pub fn to_epoch(self, scale: TimeScale) -> Option<Epoch> {
        if self.month == 0
            || self.month > 12
            || self.day == 0
            || self.day > days_in_month(self.year, self.month)
            || self.hour > 23
            || self.minute > 59
            || self.nanos >= 1_000_000_000
        {
            return None;
        }
        if self.second == 60 {
            if scale != TimeScale::UTC
                || self.hour != 23
                || self.minute != 59
                || !leap_second_day(self.year, self.month, self.day)
            {
                return None;
            }
            // 23:59:59.x UTC is before the step, so hifitime's UTC -> TAI (by label) is right
            // for it; the leap second is the next SI second.
            let e = Epoch::maybe_from_gregorian(
                self.year, self.month, self.day, 23, 59, 59, self.nanos, scale,
            )
            .ok()?;
            return Some(to_tai(e) + Duration::from_total_nanoseconds(NS_PER_S));
        }
        if self.second > 59 {
            return None;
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

/// Epoch text as parsed: the calendar time with its fraction cut at the nanosecond, and what
/// rounding to the nearest nanosecond (ties to even) adds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EpochText {
    /// The calendar time, fraction truncated to nine digits.
    pub time: CalendarTime,
    /// A trailing `Z` (UTC) was present.
    pub zulu: bool,
    /// Rounding adds one nanosecond to `time` (the dropped digits were above half, or half
    /// with an odd ninth digit).
    pub round_up: bool,
    /// The text had non-zero digits beyond the ninth: the epoch is rounded to 1 ns.
    pub rounded: bool,
}

impl EpochText {
    /// The epoch, rounded to the nanosecond, in the given scale ([`CalendarTime::to_epoch`]).
    pub fn to_epoch(&self, scale: TimeScale) -> Option<Epoch> {
        let e = self.time.to_epoch(scale)?;
        if !self.round_up {
            return Some(e);
        }
        // One nanosecond later in elapsed time: the carry may cross into the next second,
        // day, or a leap second.
        let later = to_counting(e, counting_scale(scale)) + Duration::from_total_nanoseconds(1);
        Some(in_scale(later, scale))
    }
}

/// A decimal fraction of a second at the nanosecond.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FractionNs {
    /// The first nine digits, as nanoseconds.
    pub nanos: u32,
    /// Rounding to the nearest nanosecond, ties to even, adds one nanosecond.
    pub round_up: bool,
    /// Non-zero digits beyond the ninth were present (the value is rounded).
    pub rounded: bool,
}

/// The digits after a decimal point (at least one, only digits) as nanoseconds with their
/// rounding, for readers that split epochs themselves (SP3).
pub fn fraction_ns(digits: &[u8]) -> Option<FractionNs> {
    if digits.is_empty() || !digits.iter().all(u8::is_ascii_digit) {
        return None;
    }
    let mut nanos = 0u32;
    for k in 0..9 {
        nanos = nanos * 10 + digits.get(k).map_or(0, |&b| u32::from(b - b'0'));
    }
    let extra = digits.get(9..).unwrap_or(&[]);
    let first = extra.first().map_or(0, |&b| b - b'0');
    let sticky = extra.iter().skip(1).any(|&b| b != b'0');
    let round_up = first > 5 || (first == 5 && (sticky || nanos % 2 == 1));
    Some(FractionNs {
        nanos,
        round_up,
        rounded: first != 0 || sticky,
    })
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

fn days_in_month(year: i32, month: u8) -> u8 {
    match month {
        2 if is_leap(year) => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    }
}

/// Month and day of a 1-based day of year.
fn month_day(year: i32, doy: u32) -> Option<(u8, u8)> {
    let mut d = doy;
    if d == 0 {
        return None;
    }
    for m in 1..=12u8 {
        let len = u32::from(days_in_month(year, m));
        if d <= len {
            return Some((m, d as u8));
        }
        d -= len;
    }
    None
}

/// Parses a CCSDS/ISO epoch without time scale, any number of decimals (see [`EpochText`]).
pub fn parse_epoch_text(text: &str) -> Option<EpochText> {
    let b = text.trim().as_bytes();
    let (b, zulu) = match b.last() {
        Some(b'Z') | Some(b'z') => (&b[..b.len() - 1], true),
        _ => (b, false),
    };
    let t = b.iter().position(|&c| c == b'T' || c == b't')?;
    let (date, time) = (&b[..t], &b[t + 1..]);
    let dash = date.iter().position(|&c| c == b'-')?;
    if dash != 4 {
        return None;
    }
    let year = digits(&date[..dash])? as i32;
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
    let secs = &time[6..];
    let (whole, frac) = match secs.iter().position(|&b| b == b'.') {
        Some(p) => (&secs[..p], Some(&secs[p + 1..])),
        None => (secs, None),
    };
    if whole.len() != 2 {
        return None;
    }
    let second = digits(whole)?;
    if second > 60 {
        return None;
    }
    let fraction = match frac {
        Some(f) if !f.is_empty() => fraction_ns(f)?,
        _ => FractionNs {
            nanos: 0,
            round_up: false,
            rounded: false,
        },
    };
    Some(EpochText {
        time: CalendarTime {
            year,
            month,
            day,
            hour: hour as u8,
            minute: minute as u8,
            second: second as u8,
            nanos: fraction.nanos,
        },
        zulu,
        round_up: fraction.round_up,
        rounded: fraction.rounded,
    })
}

/// Parses a CCSDS/ISO epoch without time scale. Returns the calendar time and whether a
/// trailing `Z` was present. A fraction that would need rounding (non-zero digits beyond the
/// ninth) is refused here; [`parse_epoch_text`] accepts it and says so.
pub fn parse_calendar(text: &str) -> Option<(CalendarTime, bool)> {
    let p = parse_epoch_text(text)?;
    (!p.rounded).then_some((p.time, p.zulu))
}

/// An epoch read with its time scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParsedEpoch {
    /// The instant, rounded to the nanosecond; in TAI for a UTC leap second (module docs).
    pub epoch: Epoch,
    /// The scale the text names.
    pub scale: TimeScale,
    /// The text had more than nine significant decimals ([`EpochText::rounded`]).
    pub rounded: bool,
}

/// [`parse_epoch_text`] then [`EpochText::to_epoch`] in `scale`: seconds may carry more than
/// nine decimals, rounded to the nanosecond (ties to even). Returns the epoch, whether a
/// trailing `Z` was present, and whether digits were rounded away (for a warning).
pub fn parse_calendar_rounded(text: &str, scale: TimeScale) -> Option<(Epoch, bool, bool)> {
    let p = parse_epoch_text(text)?;
    Some((p.to_epoch(scale)?, p.zulu, p.rounded))
}

/// An epoch with its time scale as users write it: `2024-03-01T12:00:00.000 UTC` (any name of
/// [`scale_from_name`]) or `2024-03-01T12:00:00Z` for UTC; any number of decimals, rounded to
/// the nanosecond (ties to even).
pub fn parse_scaled_epoch(text: &str) -> Option<ParsedEpoch> {
    let t = text.trim();
    let (p, scale) = match parse_epoch_text(t) {
        Some(p) if p.zulu => (p, TimeScale::UTC),
        Some(_) => return None,
        None => {
            let (date, scale) = t.rsplit_once(char::is_whitespace)?;
            let p = parse_epoch_text(date)?;
            if p.zulu {
                return None;
            }
            (p, scale_from_name(scale)?)
        }
    };
    Some(ParsedEpoch {
        epoch: p.to_epoch(scale)?,
        scale,
        rounded: p.rounded,
    })
}

/// As [`parse_scaled_epoch`], the epoch only.
pub fn parse_epoch_with_scale(text: &str) -> Option<Epoch> {
    parse_scaled_epoch(text).map(|p| p.epoch)
}

/// As [`parse_scaled_epoch`], the epoch and the scale the text declares.
pub fn parse_epoch_and_scale(text: &str) -> Option<(Epoch, TimeScale)> {
    parse_scaled_epoch(text).map(|p| (p.epoch, p.scale))
}

/// Epochs of one file rounded to the nanosecond, for one warning per file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RoundingTally {
    /// How many epochs (or times) were rounded.
    pub count: usize,
    /// The 1-based line of the first one (0 when none).
    pub first_line: usize,
}

impl RoundingTally {
    /// Records a rounded epoch at `line`.
    pub fn note(&mut self, line: usize) {
        if self.count == 0 || line < self.first_line {
            self.first_line = line;
        }
        self.count += 1;
    }

    /// Adds another tally (of another part of the same file).
    pub fn merge(&mut self, other: RoundingTally) {
        if other.count > 0 && (self.count == 0 || other.first_line < self.first_line) {
            self.first_line = other.first_line;
        }
        self.count += other.count;
    }

    /// The warning for `path`, when anything was rounded.
    pub fn warning(&self, path: &std::path::Path) -> Option<String> {
        (self.count > 0).then(|| {
            format!(
                "{}: {} epoch{} with more than nine decimals of a second rounded to the nanosecond; first at line {}",
                path.display(),
                self.count,
                if self.count == 1 { "" } else { "s" },
                self.first_line
            )
        })
    }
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
    format_epoch_in(epoch, epoch.time_scale)
}

/// Serialises an epoch as [`format_epoch`] writes it (for `#[serde(serialize_with)]`).
pub fn serialize_epoch<S: serde::Serializer>(epoch: &Epoch, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&format_epoch(*epoch))
}

/// As [`format_epoch`], in the given scale (`23:59:60.x` for an instant inside a UTC leap
/// second).
pub fn format_epoch_in(epoch: Epoch, scale: TimeScale) -> String {
    format!(
        "{} {}",
        format_calendar_in(epoch, scale, 3),
        scale_name(scale)
    )
}

/// Formats an epoch in its own scale as `YYYY-MM-DDThh:mm:ss.fffffffff`, trimming trailing
/// zeros of the fraction but keeping at least `min_decimals` digits. The text parses back
/// to the same epoch to the nanosecond. A UTC leap-second instant is a TAI epoch (module
/// docs), so an ephemeris' epochs are written with [`format_calendar_in`] and its scale.
pub fn format_calendar(epoch: Epoch, min_decimals: usize) -> String {
    format_calendar_in(epoch, epoch.time_scale, min_decimals)
}

/// As [`format_calendar`], the instant on the calendar of `scale`. UTC uses kappa's
/// leap-second table ([`LEAP_SECONDS`]) and writes an instant inside a leap second as
/// `23:59:60.x`.
pub fn format_calendar_in(epoch: Epoch, scale: TimeScale, min_decimals: usize) -> String {
    let (y, mo, d, h, mi, s, ns) = if scale == TimeScale::UTC && epoch.time_scale != scale {
        let t = tai_ns(epoch);
        let (label, leap) = utc_label_ns(t).unwrap_or((t, false));
        let utc = Epoch::from_duration(Duration::from_total_nanoseconds(label), TimeScale::UTC);
        let parts = utc.to_gregorian(TimeScale::UTC);
        (
            parts.0,
            parts.1,
            parts.2,
            parts.3,
            parts.4,
            parts.5 + u8::from(leap),
            parts.6,
        )
    } else {
        in_scale(epoch, scale).to_gregorian(scale)
    };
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

/// A decimal number read to integer nanoseconds of a unit: the value, the bytes used, and
/// whether it was rounded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecimalNs {
    /// The value times `unit_ns`, rounded to the nearest integer, ties to even.
    pub ns: i64,
    /// Bytes of the input the number used.
    pub used: usize,
    /// The exact value was not a whole number of nanoseconds.
    pub rounded: bool,
}

/// Significant digits kept exactly; further ones only decide rounding.
const KEPT_DIGITS: usize = 19;

/// The decimal number (optional sign, digits, optional `.` and fraction digits, optional
/// exponent `e`/`E` with optional sign and digits) at the start of `t`, times `unit_ns`
/// nanoseconds per unit, in integer nanoseconds. Exact decimal arithmetic: no binary
/// rounding; the result is rounded once to the nearest nanosecond, ties to even. `None`
/// without a digit or on overflow of i64 nanoseconds. The caller decides what may follow.
#[inline]
pub fn parse_time_prefix(t: &[u8], unit_ns: i64) -> Option<DecimalNs> {
    let (neg, mut k) = match t.first() {
        Some(b'-') => (true, 1),
        Some(b'+') => (false, 1),
        _ => (false, 0),
    };
    // The significant digits as an integer, the power of ten that scales it, whether any
    // non-zero digit was dropped beyond KEPT_DIGITS, and how many digits were seen.
    let mut mantissa: u64 = 0;
    let mut kept = 0usize;
    let mut exp10: i64 = 0;
    let mut sticky = false;
    let mut seen = 0usize;
    while k < t.len() && t[k].is_ascii_digit() {
        let d = t[k] - b'0';
        if kept < KEPT_DIGITS {
            if mantissa != 0 || d != 0 {
                mantissa = mantissa * 10 + u64::from(d);
                kept += 1;
            }
        } else {
            exp10 += 1;
            sticky |= d != 0;
        }
        k += 1;
        seen += 1;
    }
    if k < t.len() && t[k] == b'.' {
        k += 1;
        while k < t.len() && t[k].is_ascii_digit() {
            let d = t[k] - b'0';
            if kept < KEPT_DIGITS {
                if mantissa != 0 || d != 0 {
                    mantissa = mantissa * 10 + u64::from(d);
                    kept += 1;
                }
                exp10 -= 1;
            } else {
                sticky |= d != 0;
            }
            k += 1;
            seen += 1;
        }
    }
    if seen == 0 {
        return None;
    }
    if k < t.len() && (t[k] == b'e' || t[k] == b'E') {
        let mut j = k + 1;
        let eneg = match t.get(j) {
            Some(b'-') => {
                j += 1;
                true
            }
            Some(b'+') => {
                j += 1;
                false
            }
            _ => false,
        };
        let start = j;
        let mut e: i64 = 0;
        while j < t.len() && t[j].is_ascii_digit() {
            e = (e * 10 + i64::from(t[j] - b'0')).min(100_000);
            j += 1;
        }
        if j > start {
            exp10 += if eneg { -e } else { e };
            k = j;
        }
    }
    let (ns, rounded) = scale_decimal(mantissa, exp10, sticky, unit_ns)?;
    Some(DecimalNs {
        ns: if neg { -ns } else { ns },
        used: k,
        rounded,
    })
}

const POW10: [u64; 19] = {
    let mut p = [1u64; 19];
    let mut k = 1;
    while k < 19 {
        p[k] = p[k - 1] * 10;
        k += 1;
    }
    p
};

/// `mantissa * 10^exp10 * unit_ns` rounded to an integer (ties to even, `sticky` for dropped
/// non-zero digits below the mantissa), and whether it was inexact.
#[inline]
fn scale_decimal(mantissa: u64, exp10: i64, sticky: bool, unit_ns: i64) -> Option<(i64, bool)> {
    if mantissa == 0 {
        return Some((0, sticky));
    }
    // The common case, seconds with at most nine decimals, in u64 without division.
    if unit_ns == 1_000_000_000 && !sticky && (-9..=9).contains(&exp10) {
        let v = mantissa.checked_mul(POW10[(9 + exp10) as usize])?;
        return Some((i64::try_from(v).ok()?, false));
    }
    let unit = i128::from(unit_ns);
    let m = i128::from(mantissa);
    if exp10 >= 0 {
        if exp10 > 38 {
            return None;
        }
        let v = m
            .checked_mul(10i128.checked_pow(exp10 as u32)?)?
            .checked_mul(unit)?;
        return Some((i64::try_from(v).ok()?, sticky));
    }
    let shift = (-exp10) as u32;
    let num = m * unit;
    if shift > 38 {
        return Some((0, true));
    }
    let den = 10i128.pow(shift);
    let (q, r) = (num / den, num % den);
    let twice = 2 * r;
    let up = twice > den || (twice == den && (sticky || q % 2 == 1));
    let q = if up { q + 1 } else { q };
    Some((i64::try_from(q).ok()?, r != 0 || sticky))
}

/// Parses a decimal number of seconds (the whole text, ASCII whitespace trimmed) into
/// integer nanoseconds, exactly ([`parse_time_prefix`]).
pub fn parse_seconds_ns(text: &[u8]) -> Option<i64> {
    let t = trim_ascii(text);
    let d = parse_time_prefix(t, 1_000_000_000)?;
    (d.used == t.len()).then_some(d.ns)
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
    to_counting(to, sc) - to_counting(from, sc)
}

/// The instant `ns` elapsed nanoseconds after `origin`, as an epoch of `origin`'s counting
/// scale ([`counting_scale`]: TAI for a UTC origin). The same instant as [`add_ns`]'s,
/// without the conversion back to UTC labels: for the epochs an integrator's right-hand side
/// reads many times.
pub fn add_ns_counting(origin: Epoch, ns: i64) -> Epoch {
    to_counting(origin, counting_scale(origin.time_scale))
        + Duration::from_total_nanoseconds(i128::from(ns))
}

/// The epoch `ns` elapsed nanoseconds (in `origin`'s counting scale) after `origin`, in
/// `origin`'s time scale ([`in_scale`]: for a UTC origin, converted with kappa's leap-second
/// table, and in TAI when the instant is inside a leap second).
pub fn add_ns(origin: Epoch, ns: i64) -> Epoch {
    let sc = counting_scale(origin.time_scale);
    in_scale(
        to_counting(origin, sc) + Duration::from_total_nanoseconds(i128::from(ns)),
        origin.time_scale,
    )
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
    fn leap_second_table_is_hifitimes_iers_table() {
        // hifitime's table (the IERS entries) dates each step by its UTC label in seconds
        // from 1900-01-01; kappa's must hold the same steps.
        let theirs: Vec<(f64, f64)> = hifitime::leap_seconds::LatestLeapSeconds::default()
            .filter(|l| l.announced_by_iers)
            .map(|l| (l.timestamp_tai_s, l.delta_at))
            .collect();
        let ours: Vec<(f64, f64)> = STEPS
            .iter()
            .map(|&(label, after, _)| (label as f64, after as f64))
            .collect();
        assert_eq!(ours, theirs);
    }

    #[test]
    fn civil_days_agree_with_hifitime() {
        for (y, m, d) in [
            (1900, 1, 1),
            (1972, 1, 1),
            (2000, 2, 29),
            (2016, 12, 31),
            (2100, 3, 1),
        ] {
            let days = days_from_civil(y, m, d) + J1900_TO_UNIX_DAYS;
            let e = Epoch::from_gregorian(y as i32, m as u8, d as u8, 0, 0, 0, 0, TimeScale::UTC);
            assert_eq!(
                i128::from(days) * 86_400 * NS_PER_S,
                e.duration.total_nanoseconds(),
                "{y}-{m}-{d}"
            );
        }
    }

    #[test]
    fn tai_minus_utc_matches_hifitime_away_from_the_steps() {
        // hifitime's value is right except in the TAI-UTC seconds before each step (module
        // docs), so compare one minute either side of every step.
        for &(label, after, before) in &STEPS[1..] {
            for (offset_s, expected) in [(-60, before), (60, after)] {
                let tai = Epoch::from_duration(
                    Duration::from_total_nanoseconds(
                        i128::from(label + before + offset_s) * NS_PER_S,
                    ),
                    TimeScale::TAI,
                );
                assert_eq!(tai_minus_utc_s(tai), Some(expected));
                assert_eq!(tai.leap_seconds(true), Some(expected as f64));
            }
        }
    }

    /// Every second from 23:59:00 to 00:01:00 around the 2015 and 2016 leap seconds: the text
    /// parses to TAI = label + (TAI-UTC), one SI second apart, 23:59:60 included, and formats
    /// back to itself through `add_ns` from the first second (as a writer does).
    #[test]
    fn every_second_across_leap_seconds_round_trips() {
        for (day, next) in [("2015-06-30", "2015-07-01"), ("2016-12-31", "2017-01-01")] {
            let mut texts = Vec::new();
            for s in 0..=60 {
                texts.push(format!("{day}T23:59:{s:02}"));
            }
            for m in 0..=1 {
                for s in 0..60 {
                    if m == 1 && s > 0 {
                        break;
                    }
                    texts.push(format!("{next}T00:{m:02}:{s:02}"));
                }
            }
            assert_eq!(texts.len(), 122);
            let epochs: Vec<Epoch> = texts
                .iter()
                .map(|t| parse_epoch_with_scale(&format!("{t} UTC")).unwrap())
                .collect();
            let origin = epochs[0];
            assert_eq!(origin.time_scale, TimeScale::UTC);
            for (k, (t, e)) in texts.iter().zip(&epochs).enumerate() {
                let ns = offset_ns(origin, *e).unwrap();
                assert_eq!(ns, k as i64 * 1_000_000_000, "{t}");
                let back = add_ns(origin, ns);
                assert_eq!(format_calendar_in(back, TimeScale::UTC, 0), *t);
                assert_eq!(format_calendar_in(*e, TimeScale::UTC, 0), *t);
                assert_eq!(is_leap_second(back), t.ends_with(":60"), "{t}");
                if !t.ends_with(":60") {
                    assert_eq!(back.time_scale, TimeScale::UTC, "{t}");
                    assert_eq!(format_calendar(back, 0), *t);
                }
            }
            // TAI-UTC from the table: 35 before the 2015 step, 36 after (36/37 for 2016).
            let tai_text = format_calendar_in(epochs[60], TimeScale::TAI, 0);
            let expected = if day.starts_with("2015") {
                "2015-07-01T00:00:35"
            } else {
                "2017-01-01T00:00:36"
            };
            assert_eq!(tai_text, expected);
        }
    }

    #[test]
    fn utc_to_tai_is_exact_up_to_a_step() {
        // 100 ns before the 2017 step TAI-UTC is still 36 s.
        let utc = Epoch::from_gregorian(2016, 12, 31, 23, 59, 59, 999_999_900, TimeScale::UTC);
        assert_eq!(
            format_calendar_in(to_tai(utc), TimeScale::TAI, 0),
            "2017-01-01T00:00:35.9999999"
        );
        assert_eq!(tai_minus_utc_s(utc), Some(36));
        // (hifitime 4.3.2's `to_time_scale(TAI)` gives 00:00:36.9999999 here: module docs.)
    }

    #[test]
    fn leap_second_label_only_where_there_is_one() {
        assert!(parse_epoch_with_scale("2016-12-31T23:59:60 UTC").is_some());
        assert!(parse_epoch_with_scale("2016-12-31T23:59:60.999999999Z").is_some());
        // No leap second at the end of June 2016, none in TAI, none mid-day, none before the
        // table's first leap second.
        assert!(parse_epoch_with_scale("2016-06-30T23:59:60 UTC").is_none());
        assert!(parse_epoch_with_scale("2016-12-31T23:59:60 TAI").is_none());
        assert!(parse_epoch_with_scale("2016-12-31T12:59:60 UTC").is_none());
        assert!(parse_epoch_with_scale("1971-12-31T23:59:60 UTC").is_none());
        assert!(parse_epoch_with_scale("2016-12-31T23:59:61 UTC").is_none());
        assert!(parse_epoch_with_scale("2023-02-29T00:00:00 UTC").is_none());
    }

    #[test]
    fn origin_inside_a_leap_second_is_the_second_before() {
        let leap = parse_epoch_with_scale("2016-12-31T23:59:60.25 UTC").unwrap();
        let (origin, after) = origin_in(leap, TimeScale::UTC);
        assert_eq!(origin.time_scale, TimeScale::UTC);
        assert_eq!(after, 1_000_000_000);
        assert_eq!(format_calendar(origin, 0), "2016-12-31T23:59:59.25");
        assert_eq!(
            format_calendar_in(add_ns(origin, after), TimeScale::UTC, 0),
            "2016-12-31T23:59:60.25"
        );
        let plain = parse_epoch_with_scale("2016-12-31T23:59:50 UTC").unwrap();
        assert_eq!(origin_in(plain, TimeScale::UTC), (plain, 0));
    }

    #[test]
    fn many_decimals_round_to_the_nanosecond_ties_to_even() {
        let ns = |t: &str| {
            let p = parse_scaled_epoch(&format!("2024-03-01T00:00:{t} TAI")).unwrap();
            let base = Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, TimeScale::TAI);
            (offset_ns(base, p.epoch).unwrap(), p.rounded)
        };
        assert_eq!(ns("01.1234567891"), (1_123_456_789, true));
        assert_eq!(ns("01.1234567896"), (1_123_456_790, true));
        // Ties: to the even nanosecond.
        assert_eq!(ns("01.1234567885"), (1_123_456_788, true));
        assert_eq!(ns("01.1234567895"), (1_123_456_790, true));
        assert_eq!(ns("01.12345678850000000001"), (1_123_456_789, true));
        // Trailing zeros are exact.
        assert_eq!(ns("01.12345678900000"), (1_123_456_789, false));
        // A carry into the next minute, and across a leap second in UTC.
        assert_eq!(ns("59.9999999999"), (60_000_000_000, true));
        let p = parse_scaled_epoch("2016-12-31T23:59:59.9999999999 UTC").unwrap();
        assert_eq!(
            format_calendar_in(p.epoch, TimeScale::UTC, 0),
            "2016-12-31T23:59:60"
        );
        let p = parse_scaled_epoch("2016-12-31T23:59:60.99999999996 UTC").unwrap();
        assert_eq!(
            format_calendar_in(p.epoch, TimeScale::UTC, 0),
            "2017-01-01T00:00:00"
        );
        assert_eq!(p.epoch.time_scale, TimeScale::UTC);
        // The calendar-only parser still refuses what would need rounding.
        assert!(parse_calendar("2024-03-01T00:00:01.1234567891").is_none());
        assert!(parse_calendar("2024-03-01T00:00:01.1234567890").is_some());
    }

    #[test]
    fn time_prefix_is_exact_decimal_arithmetic() {
        let p = |t: &str, unit: i64| {
            parse_time_prefix(t.as_bytes(), unit).map(|d| (d.ns, d.used, d.rounded))
        };
        assert_eq!(
            p("1.5e3,", 1_000_000_000),
            Some((1_500_000_000_000, 5, false))
        );
        assert_eq!(p("-2.5e-10", 1_000_000_000), Some((-0, 8, true)));
        assert_eq!(p("3.5e-9", 1_000_000_000), Some((4, 6, true)));
        // Days: 1e-9 d is 86.4 us, kept exactly rather than at 1e-9 of the unit.
        assert_eq!(
            p("0.123456789012", 86_400_000_000_000),
            Some((10_666_666_570_637, 14, true))
        );
        assert_eq!(p("1.5", 60_000_000_000), Some((90_000_000_000, 3, false)));
        // Large values stay exact (an f64 product would not).
        assert_eq!(
            p("153722867.280912930", 60_000_000_000),
            Some((9_223_372_036_854_775_800, 19, false))
        );
        assert_eq!(p("153722867.29", 60_000_000_000), None);
        assert_eq!(
            p("00000000000000000000000001.25", 1_000_000_000),
            Some((1_250_000_000, 29, false))
        );
        assert_eq!(p("-", 1), None);
        assert_eq!(p("e5", 1), None);
    }

    #[test]
    fn elapsed_time_counts_leap_seconds() {
        // 2000-01-01 to 2007-04-05, both 12:00 UTC: 2651 days and the 2005 leap second.
        let a = Epoch::from_gregorian(2000, 1, 1, 12, 0, 0, 0, TimeScale::UTC);
        let b = Epoch::from_gregorian(2007, 4, 5, 12, 0, 0, 0, TimeScale::UTC);
        assert_eq!(offset_ns(a, b), Some((2651 * 86_400 + 1) * 1_000_000_000));
        assert_eq!(add_ns(a, (2651 * 86_400 + 1) * 1_000_000_000), b);
    }

    /// `add_ns_counting` is `add_ns`'s instant in the counting scale: across the 2005 leap
    /// second (inside it too) from a UTC origin, every elapsed time from the origin and from
    /// a third epoch agrees to the nanosecond, and the epoch is TAI.
    #[test]
    fn counting_epochs_are_the_same_instants() {
        let a = Epoch::from_gregorian(2005, 12, 31, 23, 59, 50, 0, TimeScale::UTC);
        let c = Epoch::from_gregorian(2006, 1, 1, 0, 0, 30, 0, TimeScale::UTC);
        for s in 0..25 {
            let ns = s * 1_000_000_000 + 250_000_000;
            let (utc, tai) = (add_ns(a, ns), add_ns_counting(a, ns));
            assert_eq!(tai.time_scale, TimeScale::TAI);
            assert_eq!(offset_ns(a, tai), Some(ns));
            assert_eq!(offset_ns(a, utc), offset_ns(a, tai));
            assert_eq!(offset_ns(c, utc), offset_ns(c, tai));
        }
        let t = Epoch::from_gregorian(2020, 1, 1, 0, 0, 0, 0, TimeScale::TT);
        assert_eq!(add_ns_counting(t, 5), add_ns(t, 5));
    }
}
