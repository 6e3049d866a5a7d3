//! A fused cloud as raw bits, for tests that compare two clouds bit for bit.

use registration::FusedCloud;

/// Every array of the cloud as raw bits (NaN compares equal to itself).
pub fn bits(c: &FusedCloud) -> Vec<u32> {
    let mut out = Vec::new();
    for p in c.position.iter().chain(&c.normal) {
        out.extend(p.iter().map(|x| x.to_bits()));
    }
    for v in [&c.temperature, &c.uv, &c.uv_score] {
        out.extend(v.iter().map(|x| x.to_bits()));
    }
    out.extend(c.rgb.iter().flatten().map(|&x| x as u32));
    out.extend(c.flags.iter().map(|&x| x as u32));
    out
}
