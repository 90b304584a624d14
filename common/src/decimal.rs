//! Decimal text of floats at a fixed number of places, as `format!("{:.6}", x)` writes it,
//! without its exact big-number arithmetic in the common case: the trajectory CSV writes
//! ten such numbers per sampling tick.

/// Largest magnitude taken by the fast path: `x * 10^places` then stays below 2^40, so its
/// rounding error (under 2^-13) cannot move it across a half.
const FAST_MAX: f64 = 1e6;

/// How close to a half (in units of the last place) the scaled value may come before the
/// exact formatter decides.
const TIE_MARGIN: f64 = 1e-3;

/// Most decimal places the fast path writes.
pub const MAX_PLACES: usize = 6;

/// Append `x` with six decimals, byte for byte as `{:.6}` writes it (round half to even on
/// the exact binary value; `-0.000000` for a negative that rounds to zero; `NaN`, `inf`).
pub fn push_fixed6(out: &mut String, x: f64) {
    push_fixed(out, x, 6);
}

/// Append `x` with `places` decimals (at most [`MAX_PLACES`]), byte for byte as
/// `format!("{x:.places$}")` writes it.
pub fn push_fixed(out: &mut String, x: f64, places: usize) {
    match Fast::of(x, places) {
        // Only ASCII digits, a sign and a point: always UTF-8.
        Some(f) => out.push_str(std::str::from_utf8(f.text()).unwrap_or_default()),
        None => {
            let _ = std::fmt::Write::write_fmt(out, format_args!("{x:.places$}"));
        }
    }
}

/// Two decimal digits of every number below 100.
const PAIRS: [u8; 200] = {
    let mut t = [0u8; 200];
    let mut i = 0;
    while i < 100 {
        t[2 * i] = b'0' + (i / 10) as u8;
        t[2 * i + 1] = b'0' + (i % 10) as u8;
        i += 1;
    }
    t
};

/// Powers of ten up to `10^MAX_PLACES`.
const POW10: [u64; MAX_PLACES + 1] = [1, 10, 100, 1_000, 10_000, 100_000, 1_000_000];

/// [`push_fixed6`] into bytes (UTF-8 text), for a caller that builds a line of them.
pub fn push_fixed6_bytes(out: &mut Vec<u8>, x: f64) {
    push_fixed_bytes(out, x, 6);
}

/// [`push_fixed`] into bytes (UTF-8 text). `places` above [`MAX_PLACES`] is written by the
/// standard formatter.
pub fn push_fixed_bytes(out: &mut Vec<u8>, x: f64, places: usize) {
    match Fast::of(x, places) {
        Some(f) => out.extend_from_slice(f.text()),
        None => {
            let _ = std::io::Write::write_fmt(out, format_args!("{x:.places$}"));
        }
    }
}

/// The text of a number the fast path writes, on the stack: a sign, at most 8 integer
/// digits, a point and at most [`MAX_PLACES`] decimals.
struct Fast {
    buf: [u8; 16],
    len: usize,
}

impl Fast {
    /// `x` with `places` decimals, or `None` where the standard formatter must decide (NaN,
    /// infinities, magnitudes from [`FAST_MAX`], values within [`TIE_MARGIN`] of a tie).
    fn of(x: f64, places: usize) -> Option<Self> {
        let a = x.abs();
        if a.is_nan() || a >= FAST_MAX || places > MAX_PLACES {
            return None;
        }
        let unit = POW10[places];
        let scaled = a * unit as f64;
        // Below 2^40: the truncation is the floor, and both it and `frac` are exact (no
        // call to `floor` or `round`, which this target has no instruction for).
        let whole = scaled as u64;
        let frac = scaled - whole as f64;
        if (frac - 0.5).abs() < TIE_MARGIN {
            return None;
        }
        let n = whole + u64::from(frac > 0.5);
        let mut f = Fast {
            buf: [b'0'; 16],
            len: 0,
        };
        if x.is_sign_negative() {
            f.push(b'-');
        }
        f.int(n / unit);
        if places > 0 {
            f.push(b'.');
            f.decimals(n % unit, places);
        }
        Some(f)
    }

    fn text(&self) -> &[u8] {
        &self.buf[..self.len]
    }

    fn push(&mut self, b: u8) {
        self.buf[self.len] = b;
        self.len += 1;
    }

    /// `d` as `places` digits with their leading zeros, two at a time from the right.
    fn decimals(&mut self, mut d: u64, places: usize) {
        let digits = &mut self.buf[self.len..self.len + places];
        let mut at = places;
        while at >= 2 {
            at -= 2;
            let k = (d % 100) as usize * 2;
            digits[at..at + 2].copy_from_slice(&PAIRS[k..k + 2]);
            d /= 100;
        }
        if at == 1 {
            digits[0] = b'0' + d as u8;
        }
        self.len += places;
    }

    /// The decimal digits of `i` (below 10^8).
    fn int(&mut self, mut i: u64) {
        let mut int = [0u8; 8];
        let mut k = int.len();
        loop {
            if i < 10 {
                k -= 1;
                int[k] = b'0' + i as u8;
                break;
            }
            k -= 2;
            let d = (i % 100) as usize * 2;
            int[k..k + 2].copy_from_slice(&PAIRS[d..d + 2]);
            i /= 100;
            if i == 0 {
                break;
            }
        }
        let n = int.len() - k;
        self.buf[self.len..self.len + n].copy_from_slice(&int[k..]);
        self.len += n;
    }
}

/// `x` as [`push_fixed6`] writes it, read back: the nearest float to its six-decimal text
/// (what parsing that text gives), without the text in the common case.
pub fn round6(x: f64) -> f64 {
    let a = x.abs();
    let scaled = a * 1e6;
    let frac = scaled - scaled.floor();
    if a.is_nan() || a >= FAST_MAX || (frac - 0.5).abs() < TIE_MARGIN {
        return format!("{x:.6}").parse().unwrap_or(f64::NAN);
    }
    // Both exact (below 2^53), so the quotient is the float nearest the decimal.
    let r = scaled.round() / 1e6;
    if x.is_sign_negative() {
        -r
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same(x: f64) {
        for places in 0..=MAX_PLACES {
            let mut s = String::new();
            push_fixed(&mut s, x, places);
            assert_eq!(s, format!("{x:.places$}"), "{x:e} at {places} places");
        }
        let mut s = String::new();
        push_fixed6(&mut s, x);
        assert_eq!(s, format!("{x:.6}"), "{x:e} (bits {:#x})", x.to_bits());
        let back: f64 = s.parse().unwrap();
        let r = round6(x);
        assert!(
            r.to_bits() == back.to_bits() || (r.is_nan() && back.is_nan()),
            "{x:e}: {r:e} against {back:e}"
        );
    }

    #[test]
    fn writes_what_the_standard_formatter_writes() {
        for x in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5,
            5e-7,
            -5e-7,
            1.5e-6,
            2.5e-6,
            4.9999999e-7,
            1e-9,
            -1e-9,
            0.1234565,
            0.1234575,
            999_999.999_999_5,
            999_999.999_999_4,
            1e6,
            -1e6,
            1e300,
            f64::MIN_POSITIVE,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            std::f64::consts::PI,
            21.54,
        ] {
            same(x);
        }
        // Fixed seed: magnitudes from 1e-9 to 1e7, both signs, and values on a grid of
        // half-millionths (ties and their neighbours), and ties at fewer places; each at
        // every number of places.
        let mut s = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for _ in 0..100_000 {
            let r = next();
            let mant = (r >> 11) as f64 / (1u64 << 53) as f64;
            let exp = (r % 17) as i32 - 9;
            let x = mant * 10f64.powi(exp);
            same(if r & 1 == 0 { x } else { -x });
            let k = (next() % 4_000_000) as f64;
            let half = (k + 0.5) / 1e6;
            same(half);
            same(-half);
            same(f64::from_bits(half.to_bits() + 1));
            same(f64::from_bits(half.to_bits() - 1));
            // A tie at fewer places: (k + 1/2) units of the last of `p` places.
            let p = (next() % MAX_PLACES as u64) as i32;
            let coarse = (k + 0.5) / 10f64.powi(p);
            same(coarse);
            same(f64::from_bits(coarse.to_bits() + 1));
        }
    }
}
