// The operator's page: live from /api/events (server-sent events), commands to /api/command.
// Everything the controller sends is written with textContent, never parsed as HTML.
"use strict";

const HMI = (() => {
  const $ = (id) => document.getElementById(id);
  const SYMBOL = { sequence: "→", selector: "?", parallel: "⇉", decorator: "◇", condition: "○", skill: "▶", action: "■" };

  function el(tag, text, cls) {
    const e = document.createElement(tag);
    if (text !== undefined && text !== null) e.textContent = String(text);
    if (cls) e.className = cls;
    return e;
  }

  function row(cells) {
    const tr = document.createElement("tr");
    for (const c of cells) tr.appendChild(c instanceof Node ? wrap(c) : el("td", c));
    return tr;
  }

  function wrap(node) { const td = document.createElement("td"); td.appendChild(node); return td; }

  function fmt(value, digits = 1, unit = "") {
    if (value === null || value === undefined) return "–";
    return `${Number(value).toFixed(digits)}${unit}`;
  }

  function percent(value) { return value === null || value === undefined ? "–" : `${(100 * value).toFixed(0)} %`; }

  function clock(epochS) { return new Date(epochS * 1000).toLocaleTimeString(); }

  function watchLink(source, onAlive) {
    source.onopen = () => { $("link").textContent = "live"; onAlive && onAlive(); };
    source.onerror = () => { $("link").textContent = "connection lost, reconnecting…"; };
  }

  // ------------------------------------------------------------------------------ the cell page

  function cellPage() {
    const cell = decodeURIComponent(location.pathname.split("/").filter(Boolean)[1] || "cell0");
    document.title = `Cell ${cell} – shoepack`;
    $("cell-id").textContent = cell;
    let allowed = [];
    let tokenRequired = false;
    let heardAt = 0;

    fetch("/api/info").then((r) => r.json()).then((info) => {
      tokenRequired = info.token_required;
      $("token-box").hidden = !tokenRequired;
      const box = $("buttons");
      for (const name of info.commands) {
        const b = el("button", name, `cmd-${name}`);
        b.dataset.command = name;
        b.disabled = true;
        b.addEventListener("click", () => send(name));
        box.appendChild(b);
      }
      enable();
    });

    function enable() {
      for (const b of document.querySelectorAll("#buttons button")) b.disabled = !allowed.includes(b.dataset.command);
    }

    function say(text, ok) {
      const m = $("message");
      m.hidden = false;
      m.className = ok ? "message ok" : "message";
      m.textContent = text;
    }

    async function send(name) {
      const headers = { "Content-Type": "application/json" };
      if (tokenRequired) headers.Authorization = `Bearer ${$("token").value}`;
      try {
        const r = await fetch("/api/command", { method: "POST", headers, body: JSON.stringify({ command: name, cell }) });
        const body = await r.json();
        if (r.ok) say(`${name}: taken, the cell is ${body.state}`, true);
        else say(`${name} refused (${r.status}): ${body.detail}`, false);
      } catch (err) {
        say(`${name}: the HMI did not answer (${err})`, false);
      }
      refreshActions();
    }

    async function refreshActions() {
      const r = await fetch(`/api/actions?cell=${encodeURIComponent(cell)}`);
      if (!r.ok) return;
      const list = $("actions");
      list.replaceChildren(...(await r.json()).slice(0, 20).map((a) =>
        el("li", `${clock(a.time)} ${a.command ?? "(malformed)"} → ${a.status} ${a.outcome}`)));
    }

    function showState(s) {
      heardAt = Date.now();
      const badge = $("state");
      badge.textContent = s.state;
      badge.className = `state state-${s.state}`;
      badge.dataset.state = s.state;
      $("mode").textContent = s.mode ?? "–";
      $("step").textContent = s.step ?? "–";
      $("guidance").textContent = s.guidance ?? "";
      allowed = s.allowed_commands || [];
      enable();
    }

    function showTree(t) {
      const box = $("tree");
      const rows = t.nodes.map((n) => {
        const div = el("div", null, `node${n.on_branch ? " branch" : ""}`);
        div.style.paddingLeft = `${4 + 16 * n.depth}px`;
        div.dataset.status = n.status;
        div.appendChild(el("span", n.status.slice(0, 4).toLowerCase(), `st st-${n.status}`));
        div.appendChild(document.createTextNode(` ${SYMBOL[n.kind] || "•"} ${n.name}`));
        return div;
      });
      box.replaceChildren(...rows);
      $("tree-tip").textContent = !t.tip ? "" : t.status === "RUNNING" ? `running: ${t.tip}` : `ended ${t.status.toLowerCase()} at: ${t.tip}`;
      const tip = box.querySelector(".node.branch:last-of-type");
      if (tip) tip.scrollIntoView({ block: "nearest" });
    }

    function showPair(p) {
      const info = p.index === null ? "none yet" : `pair ${p.index + 1}`
        + (p.combo ? `, ${p.combo}` : "") + (p.running ? `, running ${p.running}` : "")
        + (p.planned && !p.ended ? ` (plan: ${p.planned.skill}, expects ${p.planned.expected}, ${fmt(p.planned.robot_time_s, 1)} s)` : "")
        + (p.ended ? (p.success ? ": packed" : `: NOT packed (${p.failure})`) : "");
      $("pair-info").textContent = info;
      $("steps").replaceChildren(...p.steps.map((s, i) =>
        row([i + 1, s.skill, s.result, s.goal ?? "", fmt(s.robot_time_s, 1), s.message ?? ""])));
    }

    function showFigures(f) {
      const dl = $("figures");
      const items = [];
      if (!f.logged) {
        items.push(["production log", "off (the controller runs with --no-log)"]);
      } else {
        const g = f.figures;
        items.push(["pairs packed", `${g.pairs_packed} of ${g.cycles}`], ["success rate", percent(g.success_rate)],
          ["pairs per hour", fmt(g.pairs_per_hour, 0)], ["robot time per pair", fmt(g.mean_robot_time_s, 1, " s")],
          ["retries per pair", fmt(g.mean_retries, 2)]);
        const causes = f.failures_by_cause.map((c) => {
          const li = el("li", `${c.pairs} × ${c.cause.replaceAll("_", " ")}: ${c.meaning}`);
          li.title = c.example;
          return li;
        });
        $("failures").replaceChildren(...(causes.length ? causes : [el("li", "none")]));
        $("last-pairs").replaceChildren(...f.last_pairs.map((c) =>
          row([c.id, c.combo, c.outcome ?? "running", fmt(c.robot_time_s, 1), c.failure ?? ""])));
      }
      $("figures-since").textContent = `since ${clock(f.since)}`;
      dl.replaceChildren(...items.flatMap(([k, v]) => [el("dt", k), el("dd", v)]));
    }

    function showPerception(h) {
      $("frame").src = `/api/frame.jpg?cell=${encodeURIComponent(cell)}&seq=${h.seq}`;
      $("frame").dataset.seq = h.seq;
      $("frame-info").textContent = `frame ${h.seq}, ${clock(h.stamp)}`;
      const lines = h.shoes.map((s) => `${s.where}: ${s.state}${s.side ? ` (${s.side} side up)` : ""}`);
      if (!h.box) lines.push("box: not found");
      for (const p of h.problems) lines.push(`problem: ${p}`);
      for (const n of h.notes ?? []) lines.push(`note: ${n}`);  // what perception decided beyond the frame
      $("shoes").replaceChildren(...lines.map((t) => el("li", t)));
    }

    const source = new EventSource(`/api/events?cell=${encodeURIComponent(cell)}`);
    watchLink(source);
    const handlers = { state: showState, tree: showTree, pair: showPair, figures: showFigures, perception: showPerception };
    for (const [kind, show] of Object.entries(handlers)) {
      source.addEventListener(kind, (e) => show(JSON.parse(e.data)));
    }
    setInterval(() => {
      if (heardAt && Date.now() - heardAt > 5000) {
        $("link").textContent = `cell not heard for ${((Date.now() - heardAt) / 1000).toFixed(0)} s`;
      }
    }, 1000);
    refreshActions();
  }

  // ------------------------------------------------------------------------------ the line view

  function linePage() {
    const source = new EventSource("/api/events?cell=*");
    watchLink(source);
    source.addEventListener("cells", (e) => {
      const cells = JSON.parse(e.data);
      $("count").textContent = `${cells.length} cell${cells.length === 1 ? "" : "s"}`;
      $("cells").replaceChildren(...cells.map((c) => {
        const link = el("a", c.cell_id);
        link.href = `/cell/${encodeURIComponent(c.cell_id)}`;
        const state = el("span", c.state ?? "?", `state state-${c.state}`);
        const packed = c.logged === false ? "log off" : `${c.pairs_packed ?? "–"}${c.cycles ? ` of ${c.cycles}` : ""}`;
        const tr = row([link, state, c.step ?? "–", packed, percent(c.success_rate),
          fmt(c.pairs_per_hour, 0), `${fmt(c.heard_s_ago, 0)} s ago`, c.guidance ?? ""]);
        tr.dataset.cell = c.cell_id;
        return tr;
      }));
    });
  }

  return { cellPage, linePage };
})();
