//! Axis ticks and number labels for the spectrum's image: rounded tick values, their labels, the
//! colour bar's counts, and short numbers for titles.

/// Tick values for [lo, hi]: multiples of 1, 2, 2.5 or 5 × 10^k, aiming at 5 to 7 of them and
/// never more than `max`; returns the values and the step.
pub fn nice_ticks(lo: f64, hi: f64, max: usize) -> (Vec<f64>, f64) {
    let span = hi - lo;
    if span.is_nan() || span <= 0.0 || span.is_infinite() {
        return (vec![lo], 1.0);
    }
    let e0 = span.log10().floor() as i32;
    // (score, step, first multiple, last multiple); the lowest score wins.
    type Choice = ((bool, bool, usize, std::cmp::Reverse<usize>), f64, i64, i64);
    let mut best: Option<Choice> = None;
    for e in e0 - 2..=e0 + 1 {
        for m in [1.0, 2.0, 2.5, 5.0] {
            let step = m * 10f64.powi(e);
            let first = (lo / step - 1e-9).ceil() as i64;
            let last = (hi / step + 1e-9).floor() as i64;
            let n = (last - first + 1).max(0) as usize;
            if n < 2 || n > max {
                continue;
            }
            let score = (
                !(5..=7).contains(&n),
                m == 2.5,
                n.abs_diff(6),
                std::cmp::Reverse(n),
            );
            if best.as_ref().is_none_or(|b| score < b.0) {
                best = Some((score, step, first, last));
            }
        }
    }
    match best {
        Some((_, step, first, last)) => ((first..=last).map(|k| k as f64 * step).collect(), step),
        None => (vec![lo, hi], span),
    }
}

/// Decimal places that show every multiple of `step` exactly.
fn decimals(step: f64) -> usize {
    (0..12)
        .find(|&d| {
            let x = step * 10f64.powi(d as i32);
            (x - x.round()).abs() < 1e-6 * x.max(1.0)
        })
        .unwrap_or(12)
}

/// A tick label: fixed decimals for ordinary values, `1.5e5` / `2.5e-4` style for large or
/// small ones.
pub fn format_tick(v: f64, step: f64) -> String {
    if v.abs() < step * 1e-6 {
        return "0".into();
    }
    if v.abs() < 1e5 && step >= 1e-3 {
        return format!("{:.*}", decimals(step), v);
    }
    let e = v.abs().log10().floor() as i32;
    let se = step.log10().floor() as i32;
    let p = (e - se).max(0) as usize + decimals(step / 10f64.powi(se));
    let s = format!("{:.*e}", p, v);
    match s.split_once('e') {
        Some((m, x)) if m.contains('.') => {
            format!("{}e{x}", m.trim_end_matches('0').trim_end_matches('.'))
        }
        _ => s,
    }
}

/// A count for the colour bar: 1, 10, 100, 1000, then 1e4, 1e5, … (or 2.5e5 for others).
pub fn format_count(c: u64) -> String {
    if c < 10_000 {
        return c.to_string();
    }
    let s = format!("{:.1e}", c as f64);
    s.replace(".0e", "e")
}

pub fn with_separators(n: u64) -> String {
    let d = n.to_string();
    let mut out = String::new();
    for (i, ch) in d.chars().enumerate() {
        if i > 0 && (d.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(ch);
    }
    out
}

/// A short general number: as written when short, else 5 significant digits (fixed notation
/// from 0.001 to 10^6, exponent notation outside).
pub fn format_g(v: f64) -> String {
    let plain = format!("{v}");
    if plain.len() <= 8 || !v.is_finite() {
        return plain;
    }
    let trim = |m: &str| m.trim_end_matches('0').trim_end_matches('.').to_string();
    let magnitude = v.abs().log10().floor() as i32;
    if (-3..6).contains(&magnitude) {
        let fixed = format!("{:.*}", (4 - magnitude).max(0) as usize, v);
        return if fixed.contains('.') {
            trim(&fixed)
        } else {
            fixed
        };
    }
    let s = format!("{v:.4e}");
    match s.split_once('e') {
        Some((m, x)) if m.contains('.') => format!("{}e{x}", trim(m)),
        _ => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_rounded_and_five_to_seven_where_possible() {
        assert_eq!(
            nice_ticks(0.0, 10.0, 7).0,
            vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]
        );
        let (t, step) = nice_ticks(-1234.5, 2345.6, 7);
        assert_eq!(step, 500.0);
        assert_eq!(t, vec![-1000.0, -500.0, 0.0, 500.0, 1000.0, 1500.0, 2000.0]);
        assert_eq!(nice_ticks(-3.2, 4.7, 7).0, vec![-2.0, 0.0, 2.0, 4.0]);
        let (t, step) = nice_ticks(0.013, 0.087, 7);
        assert_eq!(step, 0.01);
        assert_eq!(t.len(), 7);
        assert!(nice_ticks(0.0, 10.0, 3).0.len() <= 3);
        for (lo, hi) in [(-1e-7, 3e-7), (1e9, 1e9 + 77.0), (-0.5, 0.5), (12.0, 13.0)] {
            let (t, step) = nice_ticks(lo, hi, 7);
            assert!(t.len() >= 4 && t.len() <= 7, "{lo}..{hi}: {t:?}");
            assert!(t
                .iter()
                .all(|&v| v >= lo - step * 1e-6 && v <= hi + step * 1e-6));
        }
    }

    #[test]
    fn tick_labels_are_short_and_exact() {
        assert_eq!(format_tick(3.0 * 0.1, 0.1), "0.3");
        assert_eq!(format_tick(2.5, 2.5), "2.5");
        assert_eq!(format_tick(-1000.0, 500.0), "-1000");
        assert_eq!(format_tick(1e-17, 0.1), "0");
        assert_eq!(format_tick(150000.0, 50000.0), "1.5e5");
        assert_eq!(format_tick(0.00025, 0.00005), "2.5e-4");
        assert_eq!(format_tick(-0.0003, 0.0001), "-3e-4");
        assert_eq!(format_count(1000), "1000");
        assert_eq!(format_count(100000), "1e5");
        assert_eq!(format_count(250000), "2.5e5");
        assert_eq!(with_separators(1234567), "1,234,567");
        assert_eq!(format_g(-3.25), "-3.25");
        assert_eq!(format_g(1234.56789), "1234.6");
        assert_eq!(format_g(-3082.08910023329), "-3082.1");
        assert_eq!(format_g(0.0123456789), "0.012346");
        assert_eq!(format_g(123456.789), "123457");
        assert_eq!(format_g(1.5e-7 + 1e-12), "1.5e-7");
        assert_eq!(format_g(2.5e9 + 0.5), "2.5e9");
    }
}
