// The periodic grid's cells (grid_*.wgsl; included by grid_count and the coalescence
// programs that query it): cell (cx, cy, cz) of a grid of d cells a side, each coordinate
// wrapped into [0, d).

fn wrap(x: i32, d: i32) -> i32 { return ((x % d) + d) % d; }

fn cell_index(cx: i32, cy: i32, cz: i32, d: i32) -> i32 {
    return wrap(cx, d) + d * (wrap(cy, d) + d * wrap(cz, d));
}
