//! Sensor holes filled before planning, as gqcnn inpaints its depth images: a structured-light
//! camera returns 0 (or NaN) where it saw nothing (shadows at depth edges, dark or shiny
//! surfaces), and left as they are such pixels are depth edges 0.6 m deep that the antipodal
//! sampler proposes grasps on and crops the network scores.

/// Whether a pixel holds no depth.
pub fn is_hole(d: f32) -> bool {
    !(d.is_finite() && d > 0.0)
}

pub fn count(depth: &[f32]) -> usize {
    depth.iter().filter(|&&d| is_hole(d)).count()
}

/// The image with every hole filled from the outside in: ring by ring, a hole pixel takes the
/// mean of its 8 neighbours that had a depth before that ring (so the result does not depend
/// on the order pixels are visited). None when the image has no hole, or nothing but holes.
pub fn fill(depth: &[f32], width: usize, height: usize) -> Option<Vec<f32>> {
    let holes = count(depth);
    if holes == 0 || holes == depth.len() {
        return None;
    }
    let mut filled = depth.to_vec();
    let mut known: Vec<bool> = depth.iter().map(|&d| !is_hole(d)).collect();
    let neighbours = |i: usize| {
        let (x, y) = ((i % width) as i64, (i / width) as i64);
        (-1..=1)
            .flat_map(move |dy| (-1..=1).map(move |dx| (x + dx, y + dy)))
            .filter(move |&(nx, ny)| {
                (nx, ny) != (x, y) && nx >= 0 && ny >= 0 && nx < width as i64 && ny < height as i64
            })
            .map(move |(nx, ny)| ny as usize * width + nx as usize)
    };
    let mut ring: Vec<usize> = (0..depth.len())
        .filter(|&i| !known[i] && neighbours(i).any(|j| known[j]))
        .collect();
    while !ring.is_empty() {
        let values: Vec<f32> = ring
            .iter()
            .map(|&i| {
                let (sum, n) = neighbours(i)
                    .filter(|&j| known[j])
                    .fold((0.0f64, 0u32), |(s, n), j| {
                        (s + f64::from(filled[j]), n + 1)
                    });
                (sum / f64::from(n)) as f32
            })
            .collect();
        for (&i, v) in ring.iter().zip(values) {
            filled[i] = v;
            known[i] = true;
        }
        let mut next: Vec<usize> = ring
            .iter()
            .flat_map(|&i| neighbours(i))
            .filter(|&j| !known[j])
            .collect();
        next.sort_unstable();
        next.dedup();
        ring = next;
    }
    Some(filled)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hole_in_a_flat_table_becomes_the_table() {
        let (w, h) = (40, 30);
        let mut depth = vec![0.7f32; w * h];
        for y in 10..20 {
            for x in 5..25 {
                depth[y * w + x] = if x % 3 == 0 { f32::NAN } else { 0.0 };
            }
        }
        assert_eq!(count(&depth), 200);
        let filled = fill(&depth, w, h).unwrap();
        assert!(filled.iter().all(|&d| (d - 0.7).abs() < 1e-6));
    }

    #[test]
    fn a_hole_between_two_heights_takes_values_between_them() {
        let (w, h) = (10, 1);
        let depth = [0.6, 0.6, 0.0, 0.0, 0.0, 0.0, 0.7, 0.7, 0.7, 0.7];
        let filled = fill(&depth, w, h).unwrap();
        assert!(filled.iter().all(|d| (0.6..=0.7).contains(d)), "{filled:?}");
        assert_eq!(filled[2], 0.6);
        assert_eq!(filled[5], 0.7);
        assert!(fill(&[0.7; 4], 2, 2).is_none() && fill(&[0.0; 4], 2, 2).is_none());
    }
}
