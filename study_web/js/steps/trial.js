// An online trial: the clip, the choice (buttons or the keys Y/1 and P/2, R to replay),
// then what happened and the points, and N for the next trial.

import { randomId } from "../api.js";
import { Scene, Watch, play } from "../scene.js";

let current = null; // the trial on screen: {index, scenario, scene, clip, chosen, shownAt}

const signed = (fmt, x) => (x > 0 ? "+" : x < 0 ? "−" : "") + fmt(Math.abs(x));

/** @param {HTMLElement} section @param {any} state @param {any} page */
export function render(section, state, page) {
  const run = state.step.phase === "clip" ? start : resumeOutcome;
  run(page).catch(page.fail);
}

async function start(page) {
  const { $, T, state } = page;
  const index = state.step.index;
  page.show("trial");
  reset(page, index);
  // A fresh view id per showing: the server counts each showing after the first (a reload
  // mid-clip) as a replay, and a retry of this request, with the same id, once.
  const clip = await page.api.get(`${page.base}/trial?view=${randomId()}`);
  const scene = new Scene($("clip"), clip.scenario);
  const watch = new Watch();
  current = { index, clip, scenario: clip.scenario, scene, chosen: false, shownAt: null, watch };
  label(page, clip.setting, clip.scenario, clip.choices);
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

function reset(page, index) {
  const { $, T, state } = page;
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

function label(page, setting, scenario, choices) {
  const { $, T } = page;
  current.choices = choices;
  $("trial-setting").textContent = page.title(setting, scenario);
  $("clip").setAttribute("aria-label", T("clip_label", { setting: page.title(setting, scenario) }));
  $("choose-yield").querySelector("span").textContent = choices.yield;
  $("choose-pass").querySelector("span").textContent = choices.pass;
}

async function choose(page, choice) {
  const { $, T } = page;
  if (!current || current.chosen || current.shownAt === null || page.busy) return;
  current.chosen = true;
  const { index } = current;
  const reaction = Math.round(performance.now() - current.shownAt);
  for (const b of $("choices").querySelectorAll("button")) {
    b.disabled = true;
    if (b.dataset.choice === choice) b.setAttribute("aria-pressed", "true");
  }
  $("replay").disabled = true;
  $("trial-status").textContent = T("saving");
  const outcome = await page.write(`choice:${index}`, "choice", {
    trial: index,
    choice,
    reaction_ms: reaction,
    quality: current.watch.summary(),
  });
  if (outcome) showOutcome(page, outcome);
}

async function resumeOutcome(page) {
  const { $, state } = page;
  const index = state.step.index;
  page.show("trial");
  reset(page, index);
  const outcome = await page.api.get(`${page.base}/outcome`);
  const { scenario } = await page.scene(outcome.setting);
  current = { index, scenario, scene: new Scene($("clip"), scenario), chosen: true, shownAt: null };
  label(page, outcome.setting, scenario, page.choiceWords(outcome.setting, scenario.choices));
  showOutcome(page, outcome);
}

function showOutcome(page, outcome) {
  const { $, T, fmt } = page;
  const { scenario, scene, index } = current;
  $("trial-bar").value = index + 1;
  $("choices").hidden = true;
  $("outcome").hidden = false;
  $("outcome-choice").textContent = current.choices[outcome.choice];
  const points = $("outcome-points");
  points.textContent = signed(fmt, outcome.points);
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
  page.setScore(outcome.running_score);
  $("trial-status").textContent = T("happened");
  play(scene, outcome.frames, scenario.dt).then(() => {
    if (current?.index !== index) return;
    $("next").disabled = false;
    $("next").focus();
    $("trial-status").textContent = T("press_next");
  });
}

async function next(page) {
  const { $ } = page;
  if (!current || $("next").disabled) return;
  $("next").disabled = true;
  const answer = await page.write(`next:${current.index}`, "next");
  if (answer) page.render(answer);
}

function replay(page) {
  if (!current?.clip || page.$("replay").disabled) return;
  current.watch.replays += 1;
  play(current.scene, current.clip.frames, current.clip.dt, current.watch);
}

/** @param {any} page */
export function bind(page) {
  const { $ } = page;
  for (const b of $("choices").querySelectorAll("button")) {
    b.addEventListener("click", () => choose(page, b.dataset.choice).catch(page.fail));
  }
  $("replay").addEventListener("click", () => replay(page));
  $("next").addEventListener("click", () => next(page).catch(page.fail));
  document.addEventListener("keydown", (event) => {
    if (event.ctrlKey || event.metaKey || event.altKey || $("trial").hidden) return;
    if (event.target.closest?.("input, textarea, select")) return;
    const key = event.key.toLowerCase();
    if (key === "y" || key === "1") choose(page, "yield").catch(page.fail);
    else if (key === "p" || key === "2") choose(page, "pass").catch(page.fail);
    else if (key === "r") replay(page);
    else if (key === "n") next(page).catch(page.fail);
    else return;
    event.preventDefault();
  });
  window.addEventListener("resize", () => {
    if (current?.scene.frame && !current.scene.playing) current.scene.draw(current.scene.frame);
  });
}
