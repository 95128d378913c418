// The participant's page: consent, instructions, qualifying questions, the
// trials and the debrief. The server owns the state; this page renders the
// current step, so a reload or a second device resumes where the person was.

import { Api, ApiError, forgetRequestId, randomId, requestId } from "./api.js";
import { Drive } from "./drive.js";
import { Scene, Watch, measureFps, play, setCarLabel } from "./scene.js";
import { format } from "./texts.js";

const $ = (id) => document.getElementById(id);
const token = decodeURIComponent(location.pathname.split("/")[2] || "");
const base = `/api/p/${encodeURIComponent(token)}`;
const api = new Api({ onConnection: (offline) => ($("notice").hidden = !offline) });
const SECTIONS = ["check", "consent", "instructions", "question", "trial", "survey", "drive", "done"];
const scenes = new Map(); // setting -> {scenario, still}, fetched once
const stills = []; // instruction pictures, redrawn on resize

let state = null;
let drive = null; // the live drive (in-person studies), made when first needed
let busy = false; // one write at a time: a double click or a held key submits once
let current = null; // the trial on screen: {index, scenario, scene, clip, chosen, shownAt}

/** The study's words for ``key`` ({name} places filled from ``vars``). */
const T = (key, vars = {}) => format(state?.texts, key, vars);

/** Static words of the page (data-t: its text; data-t-label: its accessible name). */
function applyTexts() {
  document.documentElement.lang = state.texts.lang || "en";
  for (const el of document.querySelectorAll("[data-t]")) el.textContent = T(el.dataset.t);
  for (const el of document.querySelectorAll("[data-t-label]")) el.setAttribute("aria-label", T(el.dataset.tLabel));
  setCarLabel(T("car_label"));
}

const title = (setting, scenario) => state.texts.setting_titles?.[setting] ?? scenario.title;
const choiceWords = (setting, fallback) => state.texts.choices?.[setting] ?? fallback;

const fmt = (x) => (Math.round(x * 10) / 10).toFixed(1);
const signed = (x) => (x > 0 ? "+" : x < 0 ? "−" : "") + fmt(Math.abs(x));

function show(section) {
  $("loading").hidden = true;
  for (const name of SECTIONS) $(name).hidden = name !== section;
}

function setScore(score) {
  $("score").hidden = false;
  $("score-value").textContent = fmt(score);
}

function fail(error) {
  $("error").hidden = false;
  $("error").textContent =
    error instanceof ApiError ? error.message : T("error", { message: error.message || error });
}

/** A write under a request id that survives reloads; null if another write is under way. */
async function write(key, path, body = {}) {
  if (busy) return null;
  busy = true;
  try {
    const answer = await api.post(`${base}/${path}`, { request_id: requestId(token, key), ...body });
    forgetRequestId(token, key);
    return answer;
  } catch (error) {
    if (error instanceof ApiError && error.status === 409) {
      // Another tab or an earlier request moved on: show where the server says we are.
      forgetRequestId(token, key);
      await refresh();
      return null;
    }
    throw error;
  } finally {
    busy = false;
  }
}

async function scene(setting) {
  if (!scenes.has(setting)) scenes.set(setting, await api.get(`/api/scenarios/${setting}`));
  return scenes.get(setting);
}

async function refresh() {
  render(await api.get(base));
}

function render(next) {
  state = next;
  document.title = state.title;
  applyTexts();
  $("study-title").textContent = state.title;
  $("error").hidden = true;
  const { kind } = state.step;
  // A score only once there are trials (an ending before them has none to show).
  if (["trial", "drive", "practice"].includes(kind) || state.step.outcome === "completed") setScore(state.score);
  if (kind === "check" && state.content.unmet?.length) renderCheckFailed();
  else if (kind === "check") runCheck().catch(fail);
  else if (kind === "consent") renderConsent();
  else if (kind === "instructions") renderInstructions();
  else if (kind === "question") renderQuestion();
  else if (kind === "trial" && state.step.phase === "clip") startTrial().catch(fail);
  else if (kind === "trial") resumeOutcome().catch(fail);
  else if (kind === "practice" || kind === "drive") renderDrive();
  else if (kind === "survey") renderSurvey();
  else renderDone();
}

function surveyField(item, i) {
  const id = `survey-${i}`;
  if (item.kind === "choice" || item.kind === "likert") {
    const fieldset = document.createElement("fieldset");
    if (item.kind === "likert") fieldset.className = "likert";
    const legend = Object.assign(document.createElement("legend"), { textContent: item.text });
    fieldset.append(legend);
    const choices = item.kind === "choice" ? item.options : item.scale;
    choices.forEach((text, k) => {
      const label = Object.assign(document.createElement("label"), { className: "option" });
      const input = Object.assign(document.createElement("input"), { type: "radio", name: item.id, value: text, id: `${id}-${k}` });
      input.required = item.required;
      label.append(input, Object.assign(document.createElement("span"), { textContent: text }));
      fieldset.append(label);
    });
    return fieldset;
  }
  const label = Object.assign(document.createElement("label"), { className: "field" });
  label.append(Object.assign(document.createElement("span"), { textContent: item.text }));
  const input =
    item.kind === "text"
      ? Object.assign(document.createElement("textarea"), { rows: 3, maxLength: item.max_length })
      : Object.assign(document.createElement("input"), { type: "number", step: "any" });
  Object.assign(input, { name: item.id, id, required: item.required });
  if (item.kind === "number") {
    if (item.min !== null) input.min = item.min;
    if (item.max !== null) input.max = item.max;
  }
  label.append(input);
  return label;
}

function renderSurvey() {
  const { items } = state.content;
  $("survey-items").replaceChildren(...items.map(surveyField));
  $("survey-form").dataset.items = JSON.stringify(items.map((it) => [it.id, it.kind]));
  show("survey");
}

function submitSurvey(event) {
  event.preventDefault();
  const data = new FormData(event.target);
  const answers = {};
  for (const [id, kind] of JSON.parse(event.target.dataset.items)) {
    const value = data.get(id);
    answers[id] = value === null || value === "" ? null : kind === "number" ? Number(value) : value;
  }
  write("survey", "survey", { answers }).then((s) => s && render(s)).catch(fail);
}

/** The requirements check: measure the browser, and let the server decide. */
async function runCheck() {
  show("check");
  const { requirements } = state.content;
  $("check-heading").textContent = T("check_heading");
  $("check-failed").hidden = true;
  $("check-status").textContent = T("check_status");
  const fps = await measureFps(requirements.probe_ms || 1000);
  const pointer = matchMedia("(any-pointer: fine)").matches
    ? "fine"
    : matchMedia("(any-pointer: coarse)").matches
      ? "coarse"
      : "none";
  const answer = await write("check", "check", {
    width: Math.round(window.innerWidth),
    height: Math.round(window.innerHeight),
    pointer,
    keyboard: pointer === "fine", // a computer with a mouse or trackpad has keys too
    fps: Math.round(fps * 10) / 10,
  });
  if (answer) render(answer);
}

/** A failed check: what to change, then check again or leave (the only way to the exit). */
function renderCheckFailed() {
  show("check");
  $("check-heading").textContent = T("check_failed_heading");
  $("check-status").textContent = "";
  $("check-fixes").replaceChildren(
    ...state.content.shortfalls.map((text) => Object.assign(document.createElement("li"), { textContent: text })),
  );
  $("check-failed").hidden = false;
  showWindowSize();
  $("check-heading").focus();
}

/** The window's size now, while the participant resizes it to pass. */
function showWindowSize() {
  if (!state.content.unmet?.includes("window")) return void ($("check-window").textContent = "");
  $("check-window").textContent = T("window_now", {
    width: Math.round(window.innerWidth),
    height: Math.round(window.innerHeight),
  });
}

function recheck() {
  if (busy || $("check-failed").hidden) return;
  state.content = { requirements: state.content.requirements };
  runCheck().catch(fail);
}

function leave() {
  if ($("check-failed").hidden) return;
  write("leave", "leave").then((s) => s && render(s)).catch(fail);
}

function renderConsent() {
  $("consent-text").textContent = state.content.text;
  show("consent");
}

function renderInstructions() {
  $("instructions-text").textContent = state.content.text;
  const box = $("scenes");
  box.replaceChildren();
  stills.length = 0;
  show("instructions");
  for (const setting of state.content.settings) {
    const { scenario, still } = state.content.scenes[setting];
    const figure = document.createElement("figure");
    const canvas = document.createElement("canvas");
    canvas.setAttribute("role", "img");
    canvas.setAttribute(
      "aria-label",
      T("still_label", { setting: title(setting, scenario) }),
    );
    const caption = document.createElement("figcaption");
    caption.textContent = T("still_caption", { setting: title(setting, scenario) });
    figure.append(canvas, caption);
    box.append(figure);
    const drawn = new Scene(canvas, scenario);
    drawn.draw(still);
    stills.push(drawn);
  }
}

function renderQuestion() {
  const { content, step } = state;
  $("question-text").textContent = content.text;
  const options = $("question-options");
  options.replaceChildren(
    ...content.options.map((text, i) => {
      const label = document.createElement("label");
      label.className = "option";
      const input = document.createElement("input");
      Object.assign(input, { type: "radio", name: "answer", value: text, id: `option-${i}` });
      input.required = true;
      const span = document.createElement("span");
      span.textContent = text;
      label.append(input, span);
      return label;
    }),
  );
  const feedback = $("question-feedback");
  feedback.hidden = !step.feedback;
  if (step.feedback) {
    const left = step.attempts_left;
    feedback.textContent = `${step.feedback} ${T(left === 1 ? "tries_left_one" : "tries_left_many", { n: left })}`;
  }
  show("question");
}

async function startTrial() {
  const index = state.step.index;
  show("trial");
  resetTrial(index);
  // A fresh view id per showing: the server counts each showing after the first (a reload
  // mid-clip) as a replay, and a retry of this request, with the same id, once.
  const clip = await api.get(`${base}/trial?view=${randomId()}`);
  const scene = new Scene($("clip"), clip.scenario);
  const watch = new Watch();
  current = { index, clip, scenario: clip.scenario, scene, chosen: false, shownAt: null, watch };
  labelTrial(clip.setting, clip.scenario, clip.choices);
  if (clip.attention) {
    $("attention-note").hidden = false;
    $("attention-note").textContent = T("attention_note", { choice: clip.choices[clip.attention] });
  }
  $("trial-status").textContent = T("watch");
  await play(scene, clip.frames, clip.dt, watch);
  if (current?.index !== index || current.chosen) return;
  $("choices").hidden = false;
  $("replay").disabled = false;
  $("trial-status").textContent = T("choose_now");
  current.shownAt = performance.now();
}

function resetTrial(index) {
  current = null;
  $("trial-progress").textContent = T("trial_progress", { n: index + 1, of: state.trials });
  $("trial-bar").max = state.trials;
  $("trial-bar").value = index;
  $("choices").hidden = true;
  $("outcome").hidden = true;
  $("attention-note").hidden = true;
  $("replay").disabled = true;
  $("next").disabled = true;
  for (const b of $("choices").querySelectorAll("button")) {
    b.disabled = false;
    b.removeAttribute("aria-pressed");
  }
}

function labelTrial(setting, scenario, choices) {
  current.choices = choices;
  $("trial-setting").textContent = title(setting, scenario);
  $("clip").setAttribute(
    "aria-label",
    T("clip_label", { setting: title(setting, scenario) }),
  );
  $("choose-yield").querySelector("span").textContent = choices.yield;
  $("choose-pass").querySelector("span").textContent = choices.pass;
}

async function choose(choice) {
  if (!current || current.chosen || current.shownAt === null || busy) return;
  current.chosen = true;
  const { index } = current;
  const reaction = Math.round(performance.now() - current.shownAt);
  for (const b of $("choices").querySelectorAll("button")) {
    b.disabled = true;
    if (b.dataset.choice === choice) b.setAttribute("aria-pressed", "true");
  }
  $("replay").disabled = true;
  $("trial-status").textContent = T("saving");
  const outcome = await write(`choice:${index}`, "choice", {
    trial: index,
    choice,
    reaction_ms: reaction,
    quality: current.watch.summary(),
  });
  if (outcome) showOutcome(outcome);
}

async function resumeOutcome() {
  const index = state.step.index;
  show("trial");
  resetTrial(index);
  const outcome = await api.get(`${base}/outcome`);
  const { scenario } = await scene(outcome.setting);
  current = { index, scenario, scene: new Scene($("clip"), scenario), chosen: true, shownAt: null };
  labelTrial(outcome.setting, scenario, choiceWords(outcome.setting, scenario.choices));
  showOutcome(outcome);
}

function showOutcome(outcome) {
  const { scenario, scene, index } = current;
  $("trial-bar").value = index + 1;
  $("choices").hidden = true;
  $("outcome").hidden = false;
  $("outcome-choice").textContent = current.choices[outcome.choice];
  const points = $("outcome-points");
  points.textContent = signed(outcome.points);
  points.className = `points ${outcome.points >= 0 ? "gain" : "loss"}`;
  $("outcome-score").textContent = fmt(outcome.running_score);
  $("outcome-note").textContent = outcome.attention
    ? outcome.attention_correct
      ? T("attention_right")
      : T("attention_wrong")
    : outcome.outcome.collision
    ? T("collided")
    : outcome.outcome.first === "human"
      ? T("you_first")
      : outcome.outcome.first === "robot"
        ? T("robot_first")
        : "";
  setScore(outcome.running_score);
  $("trial-status").textContent = T("happened");
  play(scene, outcome.frames, scenario.dt).then(() => {
    if (current?.index !== index) return;
    $("next").disabled = false;
    $("next").focus();
    $("trial-status").textContent = T("press_next");
  });
}

async function next() {
  if (!current || $("next").disabled) return;
  $("next").disabled = true;
  const answer = await write(`next:${current.index}`, "next");
  if (answer) render(answer);
}

function renderDrive() {
  drive ??= new Drive(
    token,
    (next) => (next ? afterDrive(next) : refresh().catch(fail)),
    (offline) => ($("notice").hidden = !offline),
  );
  show("drive");
  if (!drive.running) drive.show(state);
}

function afterDrive(next) {
  state = next;
  setScore(next.score);
  if (next.step.kind === "done" || next.step.kind === "survey") render(next);
}

const ENDINGS = {
  completed: { heading: "completed_heading", text: (content) => content.debrief },
  "screened-out": {
    heading: "screened_out_heading",
    text: () => T("screened_out_text"),
  },
  unsupported: {
    heading: "unsupported_heading",
    text: (content, step) => T("unsupported_text", { shortfalls: list(step.shortfalls || []) }),
  },
  withdrawn: {
    heading: "declined_heading",
    text: () => T("declined_text"),
  },
  full: {
    heading: "full_heading",
    text: () => T("full_after_questions"),
  },
};

/** "a, b and c" in the study's language. */
function list(items) {
  try {
    return new Intl.ListFormat(state.texts.lang || "en", { type: "conjunction" }).format(items);
  } catch {
    return items.join("; ");
  }
}

function renderDone() {
  const { content, step } = state;
  const ending = ENDINGS[step.outcome] || ENDINGS.completed;
  $("done-heading").textContent = T(ending.heading);
  $("done-text").textContent = ending.text(content, step);
  $("done").dataset.outcome = step.outcome;
  $("done-code").hidden = !content.code;
  $("done-code-value").textContent = content.code || "";
  $("done-redirect").hidden = !content.redirect_url;
  if (content.redirect_url) {
    $("done-link").href = content.redirect_url;
    setTimeout(() => location.assign(content.redirect_url), 4000);
  }
  show("done");
}

function bind() {
  $("check-again").addEventListener("click", recheck);
  $("check-leave").addEventListener("click", leave);
  $("agree").addEventListener("click", () =>
    write("consent", "consent", { agree: true }).then((s) => s && render(s)).catch(fail),
  );
  $("decline").addEventListener("click", () =>
    write("consent", "consent", { agree: false }).then((s) => s && render(s)).catch(fail),
  );
  $("instructions-done").addEventListener("click", () =>
    write("instructions", "instructions").then((s) => s && render(s)).catch(fail),
  );
  $("question-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const picked = new FormData(event.target).get("answer");
    if (picked === null) return;
    const { step, content } = state;
    const key = `answer:${content.id}:${step.attempts_left ?? "first"}`;
    write(key, "answer", { question: content.id, answer: picked })
      .then((r) => r && render(r.state))
      .catch(fail);
  });
  for (const b of $("choices").querySelectorAll("button")) {
    b.addEventListener("click", () => choose(b.dataset.choice).catch(fail));
  }
  $("replay").addEventListener("click", replay);
  $("survey-form").addEventListener("submit", submitSurvey);
  $("next").addEventListener("click", () => next().catch(fail));
  document.addEventListener("keydown", (event) => {
    if (event.ctrlKey || event.metaKey || event.altKey || $("trial").hidden) return;
    if (event.target.closest?.("input, textarea, select")) return;
    const key = event.key.toLowerCase();
    if (key === "y" || key === "1") choose("yield").catch(fail);
    else if (key === "p" || key === "2") choose("pass").catch(fail);
    else if (key === "r") replay();
    else if (key === "n") next().catch(fail);
    else return;
    event.preventDefault();
  });
  window.addEventListener("resize", () => {
    if (!$("check-failed").hidden) showWindowSize();
    for (const s of stills) s.draw(s.frame);
    if (current?.scene.frame && !current.scene.playing) current.scene.draw(current.scene.frame);
  });
}

function replay() {
  if (!current?.clip || $("replay").disabled) return;
  current.watch.replays += 1;
  play(current.scene, current.clip.frames, current.clip.dt, current.watch);
}

bind();
refresh().catch(fail);
