// Automatic layered layout (left to right, sources to outputs) for graphs without ui
// positions: a node's column is the longest chain of links feeding it; within a column,
// nodes are ordered by the mean row of what feeds them (one barycentre sweep), then
// stacked without overlap. Pure: sizes in, positions out (canvas units).

const GAP_X = 70;
const GAP_Y = 28;

/**
 * `ids`: node ids in graph order; `feeds`: Map id -> ids it reads from (ids outside `ids`
 * are ignored; cycles are broken); `size`: id -> [w, h]; `sinks`: ids forced into the last
 * column (the outputs node). Returns Map id -> {x, y}.
 */
export function layeredLayout(ids, feeds, size, sinks = []) {
  const known = new Set(ids);
  const column = new Map();
  const visiting = new Set();
  const depth = (id) => {
    if (column.has(id)) return column.get(id);
    if (visiting.has(id)) return 0; // a cycle (an invalid graph): cut it here
    visiting.add(id);
    let d = 0;
    for (const src of feeds.get(id) || []) if (known.has(src) && src !== id) d = Math.max(d, depth(src) + 1);
    visiting.delete(id);
    column.set(id, d);
    return d;
  };
  for (const id of ids) depth(id);
  const last = Math.max(0, ...[...column].filter(([id]) => !sinks.includes(id)).map(([, d]) => d + 1));
  for (const id of sinks) if (known.has(id)) column.set(id, last);

  const columns = [];
  for (const id of ids) {
    const c = column.get(id);
    (columns[c] ||= []).push(id);
  }
  const pos = new Map();
  let x = 0;
  const row = new Map(); // id -> centre y, for the barycentre of later columns
  for (const col of columns) {
    if (!col) continue;
    const bary = (id) => {
      const ys = (feeds.get(id) || []).filter((s) => row.has(s)).map((s) => row.get(s));
      return ys.length ? ys.reduce((a, b) => a + b, 0) / ys.length : Infinity;
    };
    const order = col.map((id, i) => [bary(id), i, id]).sort((a, b) => a[0] - b[0] || a[1] - b[1]);
    const width = Math.max(...col.map((id) => size(id)[0]));
    const total = order.reduce((s, [, , id]) => s + size(id)[1] + GAP_Y, -GAP_Y);
    let y = -total / 2;
    for (const [, , id] of order) {
      const [, h] = size(id);
      pos.set(id, { x: Math.round(x), y: Math.round(y) });
      row.set(id, y + h / 2);
      y += h + GAP_Y;
    }
    x += width + GAP_X;
  }
  return pos;
}
