// Undo / redo over whole-graph snapshots (texgraph/1 JSON text). Every edit is one step;
// edits that share a coalesce key while it is held open (a slider drag, typing in a box)
// replace the step they started instead of adding one.

export class History {
  constructor(limit = 500) {
    this.limit = limit;
    this.past = [];   // snapshots before the current one
    this.future = []; // snapshots undone, newest first to redo last
    this.current = null;
    this.openKey = null;
  }

  /** Start over from `snapshot` (a load: nothing to undo). */
  reset(snapshot) {
    this.past = [];
    this.future = [];
    this.current = snapshot;
    this.openKey = null;
  }

  /** Record `snapshot` as the state after an edit; false when nothing changed. An edit with
   * the same `key` as the open one amends that step (see hold). */
  push(snapshot, key = null) {
    if (snapshot === this.current) return false;
    if (!(key !== null && key === this.openKey && this.past.length)) {
      this.past.push(this.current);
      if (this.past.length > this.limit) this.past.shift();
    }
    this.current = snapshot;
    this.future = [];
    this.openKey = key;
    return true;
  }

  /** Keep coalescing edits with `key` (e.g. while a pointer is down on a slider). */
  hold(key) {
    this.openKey = key;
  }

  /** Close the open step: the next edit is a new step even if its key matches. */
  close() {
    this.openKey = null;
  }

  undo() {
    if (!this.past.length) return null;
    this.future.push(this.current);
    this.current = this.past.pop();
    this.openKey = null;
    return this.current;
  }

  redo() {
    if (!this.future.length) return null;
    this.past.push(this.current);
    this.current = this.future.pop();
    this.openKey = null;
    return this.current;
  }
}
