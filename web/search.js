// The add-node search box: a filterable list over the registry (type names, categories and
// docs). Typing filters, arrows move the highlight, Enter or a click picks, Escape closes.

const MAX_ITEMS = 40;

/** Registry specs matching `query` (every word somewhere in type / category / doc), best
 * first: type prefix, then type substring, then category, then doc. */
export function searchSpecs(specs, query) {
  const words = query.toLowerCase().split(/\s+/u).filter(Boolean);
  const scored = [];
  for (const s of specs) {
    const type = s.type.toLowerCase();
    const hay = `${type} ${s.category} ${s.doc}`.toLowerCase();
    if (!words.every((w) => hay.includes(w))) continue;
    const w = words[0] || "";
    const score = !w ? 0 : type.startsWith(w) ? 0 : type.includes(w) ? 1
      : s.category.toLowerCase().includes(w) ? 2 : 3;
    scored.push([score, s.type, s]);
  }
  scored.sort((a, b) => a[0] - b[0] || a[1].localeCompare(b[1]));
  return scored.map((x) => x[2]);
}

export class SearchBox {
  constructor(host) {
    this.box = document.createElement("div");
    this.box.id = "node-search";
    this.box.className = "search";
    this.box.hidden = true;
    this.title = document.createElement("div");
    this.title.className = "search-title";
    this.input = document.createElement("input");
    this.input.id = "node-search-input";
    this.input.type = "text";
    this.input.placeholder = "add a node: type to filter";
    this.input.setAttribute("aria-label", "search node types");
    this.list = document.createElement("ul");
    this.box.append(this.title, this.input, this.list);
    host.append(this.box);
    this.items = [];
    this.active = 0;
    this.input.addEventListener("input", () => this.filter());
    this.input.addEventListener("keydown", (e) => this.key(e));
    this.input.addEventListener("blur", () => setTimeout(() => {
      if (!this.box.contains(document.activeElement)) this.close();
    }, 150));
  }

  get isOpen() {
    return !this.box.hidden;
  }

  /** Open at page point (x, y) over `specs`; `onPick(spec)` is called with the choice. */
  open({ x, y, specs, title = "add node", onPick }) {
    this.specs = specs;
    this.onPick = onPick;
    this.title.textContent = title;
    this.box.hidden = false;
    const w = 320;
    const h = 360;
    this.box.style.left = `${Math.max(4, Math.min(x, window.innerWidth - w - 4))}px`;
    this.box.style.top = `${Math.max(4, Math.min(y, window.innerHeight - h - 4))}px`;
    this.input.value = "";
    this.filter();
    this.input.focus();
  }

  close() {
    this.box.hidden = true;
    this.onPick = null;
  }

  filter() {
    this.items = searchSpecs(this.specs, this.input.value).slice(0, MAX_ITEMS);
    this.active = 0;
    this.list.replaceChildren(...this.items.map((s, i) => {
      const li = document.createElement("li");
      li.className = "search-item";
      li.dataset.type = s.type;
      const name = document.createElement("b");
      name.textContent = s.type;
      const cat = document.createElement("span");
      cat.className = "cat";
      cat.textContent = s.category;
      const doc = document.createElement("small");
      doc.textContent = s.doc.split(/(?<=\.)\s/u)[0];
      li.append(name, cat, doc);
      li.addEventListener("mousedown", (e) => { e.preventDefault(); this.pick(i); });
      return li;
    }));
    if (!this.items.length) {
      const li = document.createElement("li");
      li.className = "search-empty";
      li.textContent = "no node type matches";
      this.list.append(li);
    }
    this.highlight();
  }

  highlight() {
    [...this.list.children].forEach((li, i) => li.classList.toggle("active", i === this.active));
    const li = this.list.children[this.active];
    if (li) li.scrollIntoView({ block: "nearest" });
  }

  key(e) {
    if (e.key === "ArrowDown" || e.key === "ArrowUp") {
      const n = this.items.length;
      if (n) this.active = (this.active + (e.key === "ArrowDown" ? 1 : n - 1)) % n;
      this.highlight();
      e.preventDefault();
    } else if (e.key === "Enter") {
      e.preventDefault();
      if (this.items.length) this.pick(this.active);
    } else if (e.key === "Escape" || e.key === "Tab") {
      e.preventDefault();
      this.close();
    }
    e.stopPropagation();
  }

  pick(i) {
    const spec = this.items[i];
    const cb = this.onPick;
    this.close();
    if (spec && cb) cb(spec);
  }
}
