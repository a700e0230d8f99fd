//! The text of one `f64` in `trajectory.csv`: exactly the bytes of Rust's `{}` (the shortest
//! digits that read back to the same value, in plain decimal notation, never an exponent),
//! made several times faster. `core::fmt`'s shortest digits (Grisu with a Dragon
//! fallback) and its formatting machinery were the logger thread's whole cost, as large as the
//! simulation thread's physics (docs/RESULTS.md, "Where a period's time goes"). `zmij`
//! (Schubfach) finds the same shortest, closest digits (exact ties aside, which only values
//! with short binary expansions can have: those go through `{}`) in about two thirds of
//! `ryu`'s time; this module only lays the digits out the way `{}` does.
//! The module's test compares the two on millions of values.

/// Longest text of a finite f64 in `{}` notation: "-0." then 323 zeros and 17 digits
/// (subnormals), or 309 integer digits (near `f64::MAX`).
pub const MAX_LEN: usize = 400;

/// A text being written into a fixed buffer (no allocation).
struct Cursor<'a> {
    buf: &'a mut [u8; MAX_LEN],
    len: usize,
}

impl Cursor<'_> {
    fn put(&mut self, bytes: &[u8]) {
        self.buf[self.len..self.len + bytes.len()].copy_from_slice(bytes);
        self.len += bytes.len();
    }
    fn zeros(&mut self, n: usize) {
        self.buf[self.len..self.len + n].fill(b'0');
        self.len += n;
    }
}

/// Whether two shortest digit strings can be equally close to `v` (finite, non-zero). There
/// `{}` rounds the tie up and `zmij` need not, so such values go through `{}` itself. A tie
/// needs `v`'s exact decimal expansion to end in a 5 just past the shortest digits (at most
/// 17), so at most 18 significant digits: with `v = m 2^e`, `m` odd, that is `m 5^-e` of at
/// most 18 digits for `e < 0`, or an integer beyond 2^53. A trajectory's values (positions,
/// rates, forces: 52 bits of fraction) have expansions of ~50 digits and never tie.
fn may_tie(v: f64) -> bool {
    let bits = v.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let frac = bits & ((1u64 << 52) - 1);
    let (mut m, mut e) = if biased == 0 {
        (frac, -1074)
    } else {
        (frac | (1u64 << 52), biased - 1075)
    };
    let tz = m.trailing_zeros() as i32;
    m >>= tz;
    e += tz;
    if e >= 0 {
        return v.abs() >= (1u64 << 53) as f64;
    }
    // m 5^-e below 10^19 (a digit of margin); 5^28 alone is above it.
    let k = (-e) as usize;
    k < POW5.len() && u128::from(m) * POW5[k] < 10u128.pow(19)
}

/// 5^0 ..= 5^27.
const POW5: [u128; 28] = {
    let mut t = [1u128; 28];
    let mut k = 1;
    while k < 28 {
        t[k] = t[k - 1] * 5;
        k += 1;
    }
    t
};

/// The `{}` text of `v`, written into `buf`.
pub fn format_f64(v: f64, buf: &mut [u8; MAX_LEN]) -> &[u8] {
    if v.is_finite() && v != 0.0 && may_tie(v) {
        use std::io::Write;
        let mut rest = &mut buf[..];
        write!(rest, "{v}").expect("MAX_LEN holds any f64");
        let len = MAX_LEN - rest.len();
        return &buf[..len];
    }
    let mut out = Cursor { buf, len: 0 };
    write_into(&mut out, v);
    let len = out.len;
    &buf[..len]
}

fn write_into(out: &mut Cursor, v: f64) {
    if !v.is_finite() {
        out.put(if v.is_nan() {
            b"NaN"
        } else if v > 0.0 {
            b"inf"
        } else {
            b"-inf"
        });
        return;
    }
    if v == 0.0 {
        out.put(if v.is_sign_negative() { b"-0" } else { b"0" });
        return;
    }
    let mut buf = zmij::Buffer::new();
    let s = buf.format_finite(v).as_bytes();
    if !s.contains(&b'e') {
        // Plain decimal, as `{}` writes it, except that `{}` has no ".0" on integers.
        out.put(s.strip_suffix(b".0").unwrap_or(s));
        return;
    }
    // `[-]d[.ddd]e[+-]x`: collect the significant digits and where the decimal point falls
    // among them (`point` digits before it; may be <= 0 or > len).
    let (neg, s) = match s.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, s),
    };
    let mut digits = [0u8; 24];
    let mut n = 0usize;
    let mut point: i32 = 0;
    let mut seen_point = false;
    let mut leading = true;
    let mut exp: i32 = 0;
    let mut k = 0;
    while k < s.len() {
        match s[k] {
            b'.' => seen_point = true,
            b'e' => {
                exp = parse_exp(&s[k + 1..]);
                break;
            }
            d => {
                if leading && d == b'0' {
                    // A leading zero: before the point it says nothing, after it moves the
                    // point one place left of the first significant digit.
                    if seen_point {
                        point -= 1;
                    }
                } else {
                    leading = false;
                    digits[n] = d;
                    n += 1;
                    if !seen_point {
                        point += 1;
                    }
                }
            }
        }
        k += 1;
    }
    while n > 1 && digits[n - 1] == b'0' {
        n -= 1;
    }
    let point = point + exp;
    if neg {
        out.put(b"-");
    }
    let digits = &digits[..n];
    if point <= 0 {
        out.put(b"0.");
        out.zeros((-point) as usize);
        out.put(digits);
    } else if point as usize >= n {
        out.put(digits);
        out.zeros(point as usize - n);
    } else {
        let (int, frac) = digits.split_at(point as usize);
        out.put(int);
        out.put(b".");
        out.put(frac);
    }
}

fn parse_exp(s: &[u8]) -> i32 {
    let (neg, s) = match s.split_first() {
        Some((b'-', rest)) => (true, rest),
        Some((b'+', rest)) => (false, rest),
        _ => (false, s),
    };
    let e = s.iter().fold(0i32, |acc, d| acc * 10 + i32::from(d - b'0'));
    if neg {
        -e
    } else {
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(v: f64) {
        let mut buf = [0u8; MAX_LEN];
        assert_eq!(
            std::str::from_utf8(format_f64(v, &mut buf)).unwrap(),
            format!("{v}"),
            "bits {:#x}",
            v.to_bits()
        );
    }

    #[test]
    fn same_bytes_as_display() {
        for v in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            0.3,
            1e-5,
            1e-4,
            1.5e-7,
            123456.0,
            1e15,
            1e16,
            1e17,
            1.2345e21,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            f64::EPSILON,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.001,
            f64::from_bits(0x44b5_2d02_c7e1_4af6), // ~1e23, the classic hard case
            2.0_f64.powi(53),
            2.0_f64.powi(-1022) * 0.5,
        ] {
            check(v);
        }
        for e in -330..310 {
            for m in [1.0, 1.5, 9.999, 2.5, 7.0] {
                check(m * 10f64.powi(e));
                check(-m * 10f64.powi(e));
            }
        }
        // Short binary expansions, where exact ties live (e.g. 2.3e14 + 1/8).
        for e in -60..80 {
            for m in [
                1u64,
                3,
                5,
                25,
                125,
                999,
                123_456_789,
                (1 << 53) - 1,
                0x1d_cd65_0000_0001,
            ] {
                check(m as f64 * 2f64.powi(e));
                check(-(m as f64) * 2f64.powi(e));
            }
        }
        // Random bit patterns (every exponent) and random values of a trajectory's scales.
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for _ in 0..1_000_000 {
            check(f64::from_bits(next()));
            let u = (next() >> 11) as f64 / (1u64 << 53) as f64;
            check((u - 0.5) * 20.0);
            check(u * 1e-6);
            check((u * 1000.0).round() / 1000.0);
        }
    }
}
