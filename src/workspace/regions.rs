//! Pixel regions of a row-major grid: connected patches, the largest of them, boxes and the
//! convex hull of points.

/// The connected patches of the `n` cells that `member` holds, each as its cells, found by
/// flood fill from the lowest unvisited cell; `links(i)` gives the cells joined to cell `i`.
pub(super) fn components<L: IntoIterator<Item = usize>>(
    n: usize,
    member: impl Fn(usize) -> bool,
    links: impl Fn(usize) -> L,
) -> Vec<Vec<usize>> {
    let mut seen = vec![false; n];
    let mut out = Vec::new();
    for start in 0..n {
        if !member(start) || seen[start] {
            continue;
        }
        seen[start] = true;
        let (mut patch, mut stack) = (Vec::new(), vec![start]);
        while let Some(i) = stack.pop() {
            patch.push(i);
            for j in links(i) {
                if member(j) && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        out.push(patch);
    }
    out
}

/// Indices of the largest 8-connected patch of `on` in a `w x h` grid (the first of equals).
pub(super) fn largest_component(on: &[bool], w: usize, h: usize) -> Vec<usize> {
    let eight = |i: usize| {
        let (x, y) = ((i % w) as isize, (i / w) as isize);
        [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)]
            .into_iter()
            .map(move |(dx, dy)| (x + dx, y + dy))
            .filter(|&(nx, ny)| nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h)
            .map(|(nx, ny)| ny as usize * w + nx as usize)
    };
    components(on.len(), |i| on[i], eight)
        .into_iter()
        .fold(Vec::new(), |best, p| if p.len() > best.len() { p } else { best })
}

/// How many of the pixels `px` have their centres inside the box `[x1, y1, x2, y2]` (pixel edges).
pub(super) fn inside_box(px: &[usize], b: &[f32; 4], width: usize) -> usize {
    px.iter()
        .filter(|&&i| {
            let (x, y) = ((i % width) as f32 + 0.5, (i / width) as f32 + 0.5);
            (b[0]..b[2]).contains(&x) && (b[1]..b[3]).contains(&y)
        })
        .count()
}

/// The box `[x1, y1, x2, y2]` of the pixels `px` of a `width`-wide image in pixel edges, as the
/// segmentation's boxes (the last row and column end one further), None when there are none.
pub(super) fn bounds(px: &[usize], width: usize) -> Option<[f32; 4]> {
    let (xs, ys) = (px.iter().map(|&i| i % width), px.iter().map(|&i| i / width));
    let [x1, y1, x2, y2] = [xs.clone().min()?, ys.clone().min()?, xs.max()?, ys.max()?];
    Some([x1 as f32, y1 as f32, (x2 + 1) as f32, (y2 + 1) as f32])
}

/// The convex hull of `pts` (Andrew's monotone chain), counter-clockwise in a y-down image.
pub(super) fn convex_hull(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> =
            if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) >= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}
