// The experimenter's pages: sign in, studies, creating one, its links, live
// progress, exclusions, downloads and the pass % chart; for owners the
// collaborators, deleting a participant's data and the audit log. Hash routes:
// #/ lists the studies, #/study/<name> shows one, #/account changes one's own
// password, #/accounts (admins) resets, disables and creates accounts. A new
// study is a draft: its page sets the exit codes and opens (launches) it. What
// the page offers follows the caller's role in the study; the server checks the
// role on every request.

import { Api, ApiError } from "./api.js";
import { passCharts } from "./chart.js";

const $ = (id) => document.getElementById(id);
const TOKEN = "influence-admin-token";
const api = new Api({
  onConnection: (offline) => offline && showError("Connection lost. Retrying…"),
  headers: () => (sessionStorage.getItem(TOKEN) ? { authorization: `Bearer ${sessionStorage.getItem(TOKEN)}` } : {}),
});
// Statuses, roles and export tables come from the server (/api/admin/options), which has
// each in one place: the page keeps no copy that could fall behind.
let options = null;
let me = null;
let timer = null;
const may = (role, needed) => options.roles.indexOf(role) >= options.roles.indexOf(needed); // viewer < editor < owner

function showError(message) {
  $("error").hidden = !message;
  $("error").textContent = message || "";
}

function show(section) {
  for (const id of ["sign-in", "studies", "study", "account", "accounts"]) $(id).hidden = id !== section;
  $("sign-out").hidden = section === "sign-in";
  $("account-nav").hidden = section === "sign-in";
}

async function call(method, path, body) {
  try {
    const answer = await api.request(method, path, body);
    showError("");
    return answer;
  } catch (error) {
    if (error instanceof ApiError && error.status === 401) {
      sessionStorage.removeItem(TOKEN);
      route();
    } else if (error instanceof ApiError && error.body.reason === "password-change-required") {
      me = null; // an admin reset the password meanwhile: the page asks for a new one
      route();
    }
    throw error;
  }
}

function cell(text, className) {
  const td = document.createElement("td");
  td.textContent = text ?? "";
  if (className) td.className = className;
  return td;
}

function row(...cells) {
  const tr = document.createElement("tr");
  tr.append(...cells);
  return tr;
}

async function route() {
  clearInterval(timer);
  timer = null;
  if (!sessionStorage.getItem(TOKEN)) {
    show("sign-in");
    return;
  }
  try {
    me ??= await call("GET", "/api/admin/me");
    $("who").textContent = `${me.username}${me.admin ? " (admin)" : ""}`;
    $("accounts-link").hidden = !me.admin;
    // After an admin's reset the account may only choose a new password (the server
    // answers everything else 403 until then).
    if (me.must_change_password) {
      showAccount(true);
      return;
    }
    options ??= await call("GET", "/api/admin/options");
    const match = location.hash.match(/^#\/study\/(.+)$/);
    if (location.hash === "#/account") showAccount(false);
    else if (location.hash === "#/accounts" && me.admin) await showAccounts();
    else if (match) await showStudy(decodeURIComponent(match[1]));
    else await showStudies();
  } catch (error) {
    if (!(error instanceof ApiError && error.status === 401)) showError(error.message);
  }
}

// ---- studies and the create form ----

async function showStudies() {
  const studies = await call("GET", "/api/admin/studies");
  $("studies-body").replaceChildren(
    ...studies.map((s) => {
      const link = document.createElement("a");
      link.href = `#/study/${encodeURIComponent(s.name)}`;
      link.textContent = s.name;
      const name = document.createElement("td");
      name.append(link);
      const state = document.createElement("td");
      state.append(badge(s.state));
      return row(name, cell(s.config.title), state, cell(String(s.version), "num"),
        cell(s.conditions.map((c) => `${c.name} (${c.planner})`).join(", ")));
    }),
  );
  $("admin-only").hidden = !me.admin;
  $("not-admin").hidden = me.admin;
  if (me.admin) buildCreateForm();
  show("studies");
}

function badge(state) {
  const span = document.createElement("span");
  span.className = `badge ${state}`;
  span.textContent = state;
  return span;
}

function buildCreateForm() {
  const box = $("settings-options");
  if (box.childElementCount) return;
  const defaults = options.defaults;
  for (const s of options.settings) {
    const label = document.createElement("label");
    label.className = "option";
    const input = Object.assign(document.createElement("input"), { type: "checkbox", name: "settings", value: s.name });
    input.checked = defaults.settings.includes(s.name);
    const span = document.createElement("span");
    span.textContent = s.title;
    label.append(input, span);
    box.append(label);
  }
  $("create-form").elements.title.value = defaults.title;
  addCondition("stackelberg", "stackelberg");
  $("paste-form").elements.config.value = JSON.stringify({ ...defaults, name: "my-study" }, null, 2);
}

function addCondition(name = "", planner = "stackelberg") {
  const n = $("conditions").childElementCount + 1;
  const wrap = document.createElement("div");
  wrap.className = "condition-row";
  const nameInput = Object.assign(document.createElement("input"), { type: "text", value: name, placeholder: "condition name" });
  nameInput.className = "condition-name";
  nameInput.setAttribute("aria-label", `Condition ${n} name`);
  const select = document.createElement("select");
  select.className = "condition-planner";
  select.setAttribute("aria-label", `Condition ${n} robot planner`);
  for (const p of options.planners) select.append(new Option(p, p, false, p === planner));
  const remove = Object.assign(document.createElement("button"), { type: "button", textContent: "Remove" });
  remove.className = "secondary";
  remove.setAttribute("aria-label", `Remove condition ${n}`);
  remove.addEventListener("click", () => wrap.remove());
  wrap.append(nameInput, select, remove);
  $("conditions").append(wrap);
}

function formConfig(form) {
  const f = form.elements;
  const number = (v) => (v === "" ? undefined : Number(v));
  const conditions = [...$("conditions").children].map((r) => ({
    name: r.querySelector(".condition-name").value.trim(),
    planner: r.querySelector(".condition-planner").value,
  }));
  const config = {
    name: f.name.value.trim(),
    title: f.title.value.trim() || undefined,
    mode: f.mode.value,
    settings: [...form.querySelectorAll("input[name=settings]:checked")].map((i) => i.value),
    trials_per_setting: number(f.trials_per_setting.value),
    conditions,
    seed: number(f.seed.value),
    timeout_minutes: number(f.timeout_minutes.value),
  };
  if (f.within.checked) config.within = conditions.map((c) => c.name);
  return config;
}

function showFieldErrors(form, errors) {
  for (const span of form.querySelectorAll("[data-error-for]")) span.textContent = "";
  const others = [];
  for (const { field, message } of errors) {
    const top = field.split(".")[0];
    const span = form.querySelector(`[data-error-for="${top}"]`);
    if (span) span.textContent = span.textContent ? `${span.textContent}; ${message}` : message;
    else others.push(field ? `${field}: ${message}` : message);
  }
  $("create-other-errors").textContent = others.join("; ");
  form.querySelector("[data-error-for]:not(:empty)")?.previousElementSibling?.focus?.();
}

async function create(config, onErrors) {
  try {
    const study = await call("POST", "/api/admin/studies", config);
    location.hash = `#/study/${encodeURIComponent(study.name)}`;
  } catch (error) {
    if (error instanceof ApiError && error.status < 500) onErrors(error.errors.length ? error.errors : [{ field: "", message: error.message }]);
    else throw error;
  }
}

// ---- one study ----

async function showStudy(name) {
  const [study, links] = await Promise.all([
    call("GET", `/api/admin/studies/${encodeURIComponent(name)}`),
    call("GET", `/api/admin/studies/${encodeURIComponent(name)}/links`),
  ]);
  $("study-heading").textContent = `${study.name}: ${study.config.title}`;
  $("study").dataset.study = study.name;
  $("study").dataset.role = study.role;
  $("study-role").textContent = study.role;
  const owner = may(study.role, "owner");
  for (const el of document.querySelectorAll(".owner-only")) el.hidden = !owner;
  $("state-note").hidden = may(study.role, "editor");
  renderState(study);
  renderExits(study);
  $("links").replaceChildren(
    ...Object.entries(links).map(([kind, url]) => {
      const line = document.createElement("div");
      line.className = "link-row";
      const label = Object.assign(document.createElement("label"), { className: "label", textContent: kind, htmlFor: `link-${kind}` });
      const input = Object.assign(document.createElement("input"), { type: "text", readOnly: true, value: url, id: `link-${kind}` });
      const copy = Object.assign(document.createElement("button"), { type: "button", className: "secondary", textContent: "Copy" });
      copy.setAttribute("aria-label", `Copy the ${kind} link`);
      copy.addEventListener("click", () => copyText(input, kind));
      line.append(label, input, copy);
      return line;
    }),
  );
  // A table of raw ids by nature (the bonus) is an owner's: others are not offered it.
  const tables = options.exports.filter((t) => owner || !options.raw_id_exports.includes(t));
  $("downloads").replaceChildren(
    ...tables.flatMap((table) =>
      ["csv", "json"].map((format) => {
        const b = Object.assign(document.createElement("button"), { type: "button", className: "secondary", textContent: `${table} (${format.toUpperCase()})` });
        b.setAttribute("aria-label", `Download the ${table} table as ${format.toUpperCase()}`);
        b.addEventListener("click", () => download(study.name, table, format).catch((e) => showError(e.message)));
        return b;
      }),
    ),
  );
  show("study");
  if (owner) await Promise.all([refreshCollaborators(study.name), refreshAudit(study.name)]);
  await refreshMonitor(study.name);
  timer = setInterval(() => refreshMonitor(study.name).catch((e) => showError(e.message)), 3000);
}

function renderState(study) {
  const state = $("study-state");
  state.textContent = study.state;
  state.className = `badge ${study.state}`;
  $("study-version").textContent = study.version;
  const editor = may(study.role ?? $("study").dataset.role, "editor");
  // A draft is opened (launched) or given up (closed); there is nothing to pause yet.
  const draft = study.state === "draft";
  for (const b of document.querySelectorAll("[data-state]")) {
    b.disabled = !editor || b.dataset.state === study.state || (draft && b.dataset.state === "paused");
  }
  $("draft-note").hidden = !draft;
  $("state-error").hidden = true;
}

// ---- a study's exits: the codes it opens with ----

const EXIT_NAMES = { completed: "Completed", screened_out: "Screened out", declined: "Declined",
  full: "Full or closed", unsupported: "Unsupported browser" };

function exitsUsed(config) {
  // The unsupported exit only exists with a requirements check.
  return Object.keys(EXIT_NAMES).filter((e) => e !== "unsupported" || config.requirements);
}

function renderExits(study) {
  const placeholders = study.placeholder_exits || [];
  $("placeholder-warning").hidden = placeholders.length === 0;
  $("placeholder-warning").textContent = placeholders.length
    ? `Placeholder codes: the ${placeholders.map((e) => e.replace("_", " ")).join(", ")} exit` +
      `${placeholders.length > 1 ? "s still use" : " still uses"} the code a new study starts with. ` +
      "Set each exit's code (or redirect) to the study's own from Prolific before recruiting" +
      (study.state === "draft" ? ": the study opens only then." : ".")
    : "";
  const editor = may(study.role, "editor");
  $("exits-box").hidden = !editor;
  if (!editor) return;
  $("exits-form").config = study.config;
  $("exits-errors").replaceChildren();
  $("exits-fields").replaceChildren(
    ...exitsUsed(study.config).map((exit) => {
      const line = document.createElement("div");
      line.className = "exit-row";
      line.dataset.exit = exit;
      const field = (label, key, type) => {
        const wrap = Object.assign(document.createElement("label"), { className: "field" });
        const span = Object.assign(document.createElement("span"), { textContent: `${EXIT_NAMES[exit]}: ${label}` });
        const input = Object.assign(document.createElement("input"), { type, name: `${exit}.${key}`, value: study.config[exit]?.[key] ?? "" });
        input.dataset.key = key;
        wrap.append(span, input);
        return wrap;
      };
      line.append(field("code", "code", "text"), field("redirect URL", "redirect_url", "url"));
      return line;
    }),
  );
}

async function saveExits(event) {
  event.preventDefault();
  const name = $("study").dataset.study;
  const config = structuredClone(event.target.config);
  for (const line of $("exits-fields").children) {
    const value = (key) => line.querySelector(`[data-key="${key}"]`).value.trim() || null;
    config[line.dataset.exit] = { code: value("code"), redirect_url: value("redirect_url") };
  }
  $("exits-status").textContent = "";
  try {
    const study = await call("PUT", studyPath(name), config);
    renderState(study);
    renderExits(study);
    $("exits-status").textContent = `Saved (version ${study.version}).`;
    if (may(study.role, "owner")) refreshAudit(name).catch((e) => showError(e.message));
  } catch (error) {
    if (!(error instanceof ApiError) || error.status >= 500) throw error;
    const errors = error.errors.length ? error.errors : [{ field: "", message: error.message }];
    $("exits-errors").replaceChildren(...errors.map((e) =>
      Object.assign(document.createElement("li"), { textContent: e.field ? `${e.field}: ${e.message}` : e.message })));
  }
}

// ---- accounts: one's own password; an admin's resets, disabling, new accounts ----

function showAccount(forced) {
  $("must-change").hidden = !forced;
  $("password-error").hidden = true;
  $("password-status").textContent = "";
  $("account-link").hidden = forced;
  show("account");
  $("password-form").elements.current_password.focus();
}

async function changePassword(event) {
  event.preventDefault();
  const f = event.target.elements;
  const fail = (message) => {
    $("password-error").hidden = false;
    $("password-error").textContent = message;
  };
  if (f.new_password.value !== f.repeat.value) return fail("The two new passwords are not the same.");
  try {
    const done = await call("POST", "/api/admin/password", { current_password: f.current_password.value, new_password: f.new_password.value });
    event.target.reset();
    $("password-error").hidden = true;
    const forced = me?.must_change_password;
    me = null;
    $("account-link").hidden = false;
    $("password-status").textContent = `Password changed; ${done.other_tokens_revoked} other session(s) signed out.`;
    if (forced) {
      location.hash = "#/";
      await route();
    }
  } catch (error) {
    if (error instanceof ApiError && error.status < 500) fail(error.message);
    else throw error;
  }
}

function confirmAccount(heading, text, action) {
  const dialog = $("account-dialog");
  $("account-confirm-heading").textContent = heading;
  $("account-confirm-text").textContent = text;
  $("account-confirm").textContent = heading.split(" ")[0];
  $("account-confirm-form").onsubmit = async (event) => {
    event.preventDefault();
    dialog.close();
    try {
      await action();
      $("accounts-error").hidden = true;
    } catch (error) {
      $("accounts-error").hidden = false;
      $("accounts-error").textContent = error.message;
    }
    await refreshAccounts();
  };
  dialog.showModal();
}

async function showAccounts() {
  $("reset-result").hidden = true;
  $("accounts-error").hidden = true;
  await refreshAccounts();
  show("accounts");
}

async function refreshAccounts() {
  const [people, log] = await Promise.all([call("GET", "/api/admin/accounts"), call("GET", "/api/admin/audit")]);
  const path = (u) => `/api/admin/accounts/${encodeURIComponent(u)}`;
  $("accounts-body").replaceChildren(
    ...people.map((a) => {
      const actions = document.createElement("td");
      if (a.username !== me.username) { // one's own: the password page; never disabled from here
        const reset = Object.assign(document.createElement("button"), { type: "button", className: "secondary", textContent: "Reset password" });
        reset.setAttribute("aria-label", `Reset the password of ${a.username}`);
        reset.addEventListener("click", () => confirmAccount(`Reset ${a.username}'s password?`,
          "They get a temporary password to choose their own with, and every session of theirs is signed out.",
          async () => {
            const done = await call("POST", `${path(a.username)}/reset`, { confirm: true });
            $("reset-user").textContent = done.username;
            $("reset-password").textContent = done.temporary_password;
            $("reset-result").hidden = false;
          }));
        const toggle = Object.assign(document.createElement("button"), { type: "button",
          className: a.disabled ? "secondary" : "danger", textContent: a.disabled ? "Enable" : "Disable" });
        toggle.setAttribute("aria-label", `${a.disabled ? "Enable" : "Disable"} ${a.username}`);
        toggle.addEventListener("click", () => {
          if (a.disabled) {
            call("PUT", `${path(a.username)}/disabled`, { disabled: false }).then(refreshAccounts).catch((e) => showError(e.message));
          } else {
            confirmAccount(`Disable ${a.username}?`,
              "They cannot sign in, and every session of theirs stops working at once. You can enable the account again.",
              () => call("PUT", `${path(a.username)}/disabled`, { disabled: true }));
          }
        });
        actions.append(reset, " ", toggle);
      }
      const state = [a.disabled ? "disabled" : "active", a.must_change_password ? "must change password" : ""].filter(Boolean).join(", ");
      const tr = row(cell(a.username), cell(a.admin ? "admin" : "experimenter"), cell(state), actions);
      tr.dataset.account = a.username;
      return tr;
    }),
  );
  $("accounts-audit").replaceChildren(
    ...log.slice(0, 200).map((e) =>
      row(cell(e.at.replace("T", " ").slice(0, 19)), cell(e.actor), cell(e.action), cell(JSON.stringify(e.data)))),
  );
}

async function createAccount(event) {
  event.preventDefault();
  const f = event.target.elements;
  try {
    await call("POST", "/api/admin/accounts", { username: f.username.value.trim(), password: f.password.value, admin: f.admin.checked });
    event.target.reset();
    $("accounts-error").hidden = true;
    await refreshAccounts();
  } catch (error) {
    $("accounts-error").hidden = false;
    $("accounts-error").textContent = error.message;
  }
}

const studyPath = (name) => `/api/admin/studies/${encodeURIComponent(name)}`;

async function refreshCollaborators(name) {
  const people = await call("GET", `${studyPath(name)}/collaborators`);
  $("collaborators").replaceChildren(
    ...people.map((c) => {
      const remove = Object.assign(document.createElement("button"), { type: "button", className: "secondary", textContent: "Remove" });
      remove.setAttribute("aria-label", `Remove ${c.username}`);
      remove.addEventListener("click", () =>
        call("DELETE", `${studyPath(name)}/collaborators/${encodeURIComponent(c.username)}`)
          .then(() => Promise.all([refreshCollaborators(name), refreshAudit(name)]))
          .catch((e) => showError(e.message)));
      const action = document.createElement("td");
      action.append(remove);
      const tr = row(cell(c.username), cell(c.role), action);
      tr.dataset.collaborator = c.username;
      return tr;
    }),
  );
}

async function refreshAudit(name) {
  const entries = await call("GET", `${studyPath(name)}/audit`);
  $("audit").replaceChildren(
    ...entries.slice(0, 200).map((e) =>
      row(cell(e.at.replace("T", " ").slice(0, 19)), cell(e.actor), cell(e.action), cell(JSON.stringify(e.data)))),
  );
}

function confirmDelete(name, by, id) {
  const dialog = $("delete-dialog");
  const what = by === "token" ? `the participant with token ${id}` : `participant ${id}`;
  $("delete-confirm-text").textContent =
    `Every trial, trajectory, answer and event of ${what} in study ${name} is removed. This cannot be undone.`;
  $("delete-confirm-form").onsubmit = async (event) => {
    event.preventDefault();
    dialog.close();
    try {
      const done = await call("POST", `${studyPath(name)}/participants/delete`, { [by]: id, confirm: true });
      $("delete-form").reset();
      $("delete-status").textContent =
        `Deleted participant ${done.participant}: trials ${done.trials}, answers ${done.responses}, events ${done.events}` +
        (done.slot_freed ? "; their slot goes to the next arrival." : ".");
      await Promise.all([refreshMonitor(name), refreshAudit(name)]);
    } catch (error) {
      $("delete-status").textContent = error.message;
    }
  };
  dialog.showModal();
}

async function copyText(input, kind) {
  try {
    await navigator.clipboard.writeText(input.value);
  } catch {
    input.select();
    document.execCommand("copy");
  }
  $("copy-status").textContent = `Copied the ${kind} link.`;
}

async function download(name, table, format) {
  const ids = $("raw-ids").checked && may($("study").dataset.role, "owner") ? "&ids=raw" : "";
  const response = await api.request("GET", `${studyPath(name)}/export/${table}?format=${format}${ids}`, undefined, { raw: true });
  if (ids || options.raw_id_exports.includes(table)) refreshAudit(name).catch((e) => showError(e.message));
  const blob = await response.blob();
  const url = URL.createObjectURL(blob);
  const a = Object.assign(document.createElement("a"), { href: url, download: `${name}-${table}.${format}` });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}

const PAGE = 100; // participants listed at a time (the counts cover everyone)
const pages = new Map(); // study name -> offset of the participants shown

async function refreshMonitor(name) {
  if ($("study").dataset.study !== name || $("study").hidden) return;
  const offset = pages.get(name) || 0;
  const incomplete = $("curves-incomplete").checked ? "&include_incomplete=true" : "";
  const m = await call("GET", `/api/admin/studies/${encodeURIComponent(name)}/monitor?offset=${offset}&limit=${PAGE}${incomplete}`);
  const STATUSES = options.statuses;
  const head = row(...["Condition", ...STATUSES, "excluded"].map((t) => {
    const th = document.createElement("th");
    th.textContent = t;
    return th;
  }));
  const bodyRows = Object.entries(m.by_condition).map(([c, counts]) =>
    row(cell(c), ...STATUSES.map((s) => cell(String(counts[s] ?? 0), "num")), cell("–", "num")));
  const total = row(cell("all"), ...STATUSES.map((s) => cell(String(m.by_status[s] ?? 0), "num")), cell(String(m.excluded), "num"));
  total.id = "counts-total";
  const thead = document.createElement("thead");
  thead.append(head);
  const tbody = document.createElement("tbody");
  tbody.append(...bodyRows, total);
  $("counts").replaceChildren(thead, tbody);
  for (const s of STATUSES) total.children[1 + STATUSES.indexOf(s)].dataset.status = s;

  // Viewers are shown the study's pseudonyms (those of the exports), not recruitment ids.
  $("people-id-heading").textContent = m.ids === "raw" ? "Recruitment id" : "Pseudonym";
  $("people").replaceChildren(...m.people.map(personRow(name)));
  const everyone = m.page.total;
  $("people-range").textContent = m.people.length
    ? `${offset + 1}–${offset + m.people.length} of ${everyone}`
    : `none of ${everyone} here`;
  $("people-prev").disabled = offset === 0;
  $("people-next").disabled = offset + PAGE >= everyone;
  const titles = Object.fromEntries(options.settings.map((s) => [s.name, s.title]));
  const charts = passCharts(m.curves, titles);
  $("curves-sample").textContent = curvesSample(m.curves_sample);
  const none = m.curves_sample.completers_only ? "No completers yet." : "No trials yet.";
  $("charts").replaceChildren(...(charts.length ? charts : [Object.assign(document.createElement("p"), { className: "muted", textContent: none })]));
  $("updated").textContent = new Date().toLocaleTimeString();
}

// Who the curves leave out, as influence analyze's report says it.
function curvesSample(sample) {
  const why = Object.entries(sample.left_out_by_reason).map(([r, n]) => `${n} ${r}`).join(", ");
  const who = sample.completers_only ? "Completers only" : "Everyone, completed or not";
  return `${who} (${sample.participants} participant${sample.participants === 1 ? "" : "s"})${why ? `; left out: ${why}` : ""}.`;
}

function personRow(study) {
  return (p) => {
    const progress = document.createElement("td");
    const track = Object.assign(document.createElement("span"), { className: "bar-track" });
    const fill = Object.assign(document.createElement("span"), { className: "bar-fill" });
    fill.style.width = `${p.trials ? (100 * p.trials_done) / p.trials : 0}%`;
    track.append(fill);
    progress.append(track, ` ${p.trials_done} / ${p.trials}`);
    const action = document.createElement("td");
    action.append(p.excluded ? "excluded " : "");
    if (may($("study").dataset.role, "editor")) {
      const b = Object.assign(document.createElement("button"), { type: "button", className: p.excluded ? "secondary" : "danger",
        textContent: p.excluded ? "Include" : "Exclude" });
      b.setAttribute("aria-label", `${p.excluded ? "Include" : "Exclude"} participant ${p.id}`);
      b.addEventListener("click", () => toggleExclusion(study, p));
      action.append(b);
    }
    const quality = cell(p.quality.flag === null ? "–" : p.quality.flag === "ok" ? "ok" : `check: ${p.quality.reasons.join("; ")}`);
    quality.className = `quality ${p.quality.flag ?? "none"}`;
    const tr = row(cell(String(p.id), "num"), cell(p.external_id || "–"), cell(p.condition ?? "–"), cell(p.status), progress,
      cell(p.score.toFixed(1), "num"), cell(p.seconds_per_trial ?? "–", "num"), cell(p.median_reaction_ms ?? "–", "num"), quality, action);
    tr.dataset.participant = p.id;
    return tr;
  };
}

function toggleExclusion(study, p) {
  const dialog = $("exclude-dialog");
  const action = p.excluded ? "include" : "exclude";
  $("exclude-heading").textContent = `${p.excluded ? "Include" : "Exclude"} participant ${p.id}`;
  const form = $("exclude-form");
  form.reset();
  form.onsubmit = async (event) => {
    event.preventDefault();
    const reason = form.elements.reason.value.trim();
    if (!reason) return;
    dialog.close();
    await call("POST", `/api/admin/studies/${encodeURIComponent(study)}/participants/${p.id}/${action}`, { reason })
      .then(() => refreshMonitor(study))
      .catch((e) => showError(e.message));
  };
  dialog.showModal();
}

function turnPage(step) {
  const name = $("study").dataset.study;
  pages.set(name, Math.max(0, (pages.get(name) || 0) + step * PAGE));
  refreshMonitor(name).catch((e) => showError(e.message));
}

function bind() {
  $("people-prev").addEventListener("click", () => turnPage(-1));
  $("people-next").addEventListener("click", () => turnPage(1));
  $("curves-incomplete").addEventListener("change", () => refreshMonitor($("study").dataset.study).catch((e) => showError(e.message)));
  $("sign-in-form").addEventListener("submit", async (event) => {
    event.preventDefault();
    const f = event.target.elements;
    try {
      const { token } = await api.post("/api/admin/token", { username: f.username.value, password: f.password.value });
      sessionStorage.setItem(TOKEN, token);
      me = null;
      $("sign-in-error").hidden = true;
      event.target.reset();
      route();
    } catch (error) {
      $("sign-in-error").hidden = false;
      $("sign-in-error").textContent = error.message;
    }
  });
  $("sign-out").addEventListener("click", async () => {
    // The server revokes the token, so a copy of it (a shared machine) is worthless too.
    await api.post("/api/admin/sign-out", {}).catch(() => {});
    sessionStorage.removeItem(TOKEN);
    me = null;
    $("who").textContent = "";
    location.hash = "#/";
    route();
  });
  $("collaborator-form").addEventListener("submit", async (event) => {
    event.preventDefault();
    const name = $("study").dataset.study;
    const f = event.target.elements;
    try {
      await call("PUT", `${studyPath(name)}/collaborators/${encodeURIComponent(f.username.value.trim())}`, { role: f.role.value });
      $("collaborator-error").hidden = true;
      event.target.reset();
      await Promise.all([refreshCollaborators(name), refreshAudit(name)]);
    } catch (error) {
      $("collaborator-error").hidden = false;
      $("collaborator-error").textContent = error.message;
    }
  });
  $("delete-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const f = event.target.elements;
    const id = f.participant.value.trim();
    if (id) confirmDelete($("study").dataset.study, f.by.value, id);
  });
  $("delete-cancel").addEventListener("click", () => $("delete-dialog").close());
  $("add-condition").addEventListener("click", () => addCondition());
  $("create-form").addEventListener("submit", (event) => {
    event.preventDefault();
    create(formConfig(event.target), (errors) => showFieldErrors(event.target, errors)).catch((e) => showError(e.message));
  });
  $("paste-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const list = $("paste-errors");
    let config;
    try {
      config = JSON.parse(event.target.elements.config.value);
    } catch (error) {
      list.replaceChildren(Object.assign(document.createElement("li"), { textContent: `Not valid JSON: ${error.message}` }));
      return;
    }
    create(config, (errors) =>
      list.replaceChildren(...errors.map((e) => Object.assign(document.createElement("li"), { textContent: e.field ? `${e.field}: ${e.message}` : e.message }))),
    ).catch((e) => showError(e.message));
  });
  for (const b of document.querySelectorAll("[data-state]")) {
    b.addEventListener("click", async () => {
      const name = $("study").dataset.study;
      try {
        const study = await call("POST", `/api/admin/studies/${encodeURIComponent(name)}/state`, { state: b.dataset.state });
        renderState(study);
        renderExits(study);
        if (may(study.role, "owner")) refreshAudit(name).catch((e) => showError(e.message));
      } catch (error) {
        // Why the server said no (opening with placeholder codes, say), beside the buttons.
        $("state-error").hidden = false;
        $("state-error").textContent = error.message;
      }
    });
  }
  $("exits-form").addEventListener("submit", (event) => saveExits(event).catch((e) => showError(e.message)));
  $("password-form").addEventListener("submit", (event) => changePassword(event).catch((e) => showError(e.message)));
  $("new-account-form").addEventListener("submit", (event) => createAccount(event).catch((e) => showError(e.message)));
  $("account-cancel").addEventListener("click", () => $("account-dialog").close());
  $("exclude-cancel").addEventListener("click", () => $("exclude-dialog").close());
  window.addEventListener("hashchange", route);
}

bind();
route();
