//! One-sided Smirnov distribution P(Dₙ⁺ ≥ x), by the Birnbaum–Tingey sum.

/// One-sided Smirnov SF P(Dₙ⁺ ≥ x), Birnbaum–Tingey:
/// x Σ_{j=0}^{⌊n(1−x)⌋} C(n,j) (1 − x − j/n)^{n−j} (x + j/n)^{j−1}, all terms positive,
/// summed in log space.
pub fn smirnov_sf(n: u64, x: f64) -> f64 {
    if !(0.0..=1.0).contains(&x) || n == 0 {
        return f64::NAN;
    }
    if x == 0.0 {
        return 1.0;
    }
    if x == 1.0 {
        return 0.0;
    }
    if n == 1 {
        return 1.0 - x;
    }
    let nf = n as f64;
    let nx = nf * x;
    if nx <= 1.0 {
        // x ≤ 1/n: cdf = x (1 + x)^{n−1}.
        return 1.0 - x * (1.0 + x).powf(nf - 1.0);
    }
    if nx.floor() as u64 >= n - 1 {
        return (1.0 - x).powf(nf);
    }
    if n > 1_000_000 {
        let logp = -(6.0 * nf * x + 1.0).powi(2) / 18.0 / nf;
        return logp.exp();
    }
    // Number of terms: j with 1 − x − j/n > 0, i.e. j < n(1 − x).
    let jmax_f = nf * (1.0 - x);
    let mut jmax = jmax_f.floor() as u64;
    if jmax as f64 == jmax_f {
        jmax = jmax.saturating_sub(1); // that term is zero
    }
    let mut terms = Vec::with_capacity(jmax as usize + 1);
    let mut lgc = 0.0f64; // ln C(n, j)
    for j in 0..=jmax {
        if j > 0 {
            lgc += ((n - j + 1) as f64).ln() - (j as f64).ln();
        }
        let jf = j as f64;
        let a = ((nf - jf) - nx) / nf; // 1 − x − j/n
        let b = (nx + jf) / nf; // x + j/n
        let lt = lgc + (nf - jf) * a.ln() + (jf - 1.0) * b.ln();
        terms.push(lt);
    }
    let mx = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let s: f64 = terms.iter().map(|&t| (t - mx).exp()).sum();
    (x.ln() + mx + s.ln()).exp()
}
