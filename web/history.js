// Undo / redo over whole-graph snapshots (texgraph/1 JSON text). Every edit is one step;
// consecutive edits made with the same coalesce key (a slider drag, typing in a box) amend
// the step the first of them made, until close() (the pointer is released, the value
// committed) or an edit with another key.

export class History {
  constructor(limit = 500) {
    this.limit = limit;
    this.past = [];   // snapshots before the current one
    this.future = []; // snapshots undone, newest first to redo last
    this.current = null;
    this.stepKey = null; // the key of the edit that made `current`, while it may be amended
  }

  /** Start over from `snapshot` (a load: nothing to undo). */
  reset(snapshot) {
    this.past = [];
    this.future = [];
    this.current = snapshot;
    this.stepKey = null;
  }

  /** Record `snapshot` as the state after an edit; false when nothing changed. */
  push(snapshot, key = null) {
    if (snapshot === this.current) return false;
    if (key === null || key !== this.stepKey) {
      this.past.push(this.current);
      if (this.past.length > this.limit) this.past.shift();
    }
    this.current = snapshot;
    this.future = [];
    this.stepKey = key;
    return true;
  }

  /** End the open step: the next edit is a step of its own even if its key matches. */
  close() {
    this.stepKey = null;
  }

  undo() {
    if (!this.past.length) return null;
    this.future.push(this.current);
    this.current = this.past.pop();
    this.stepKey = null;
    return this.current;
  }

  redo() {
    if (!this.future.length) return null;
    this.past.push(this.current);
    this.current = this.future.pop();
    this.stepKey = null;
    return this.current;
  }
}
