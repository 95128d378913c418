// The participant's page: it renders the step the server says is theirs, so a reload or a
// second device resumes where the person was. Each kind of step (server/study/steps.py)
// has its module in ./steps/, which exports bind(page) (once, at load) and
// render(section, state, page); STEPS maps the kinds to them.

import { Api, ApiError, forgetRequestId, requestId } from "./api.js";
import { setCarLabel } from "./scene.js";
import * as check from "./steps/check.js";
import * as consent from "./steps/consent.js";
import * as done from "./steps/done.js";
import * as drive from "./steps/drive.js";
import * as instructions from "./steps/instructions.js";
import * as practice from "./steps/practice.js";
import * as question from "./steps/question.js";
import * as survey from "./steps/survey.js";
import * as trial from "./steps/trial.js";
import { format } from "./texts.js";

const STEPS = { check, consent, instructions, question, practice, drive, trial, survey, done };
// The page's sections, one per step (practice drives in the drive's).
const SECTIONS = ["check", "consent", "instructions", "question", "trial", "survey", "drive", "done"];

const $ = (id) => document.getElementById(id);
const token = decodeURIComponent(location.pathname.split("/")[2] || "");
const base = `/api/p/${encodeURIComponent(token)}`;
const api = new Api({ onConnection: (offline) => ($("notice").hidden = !offline) });
const scenes = new Map(); // setting -> {scenario, still}, fetched once

let state = null;
let busy = false; // one write at a time: a double click or a held key submits once

const fmt = (x) => (Math.round(x * 10) / 10).toFixed(1);

/** What every step module is given: the page's state and its few shared tools. */
const page = {
  $,
  api,
  base,
  token,
  fmt,
  get state() {
    return state;
  },
  get busy() {
    return busy;
  },
  /** The study's words for ``key`` ({name} places filled from ``vars``). */
  T: (key, vars = {}) => format(state?.texts, key, vars),
  title: (setting, scenario) => state.texts.setting_titles?.[setting] ?? scenario.title,
  choiceWords: (setting, fallback) => state.texts.choices?.[setting] ?? fallback,
  show(section) {
    $("loading").hidden = true;
    for (const name of SECTIONS) $(name).hidden = name !== section;
  },
  setScore(score) {
    $("score").hidden = false;
    $("score-value").textContent = fmt(score);
  },
  fail(error) {
    $("error").hidden = false;
    $("error").textContent =
      error instanceof ApiError ? error.message : page.T("error", { message: error.message || error });
  },
  /** A write under a request id that survives reloads; null if another write is under way. */
  async write(key, path, body = {}) {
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
        await page.refresh();
        return null;
      }
      throw error;
    } finally {
      busy = false;
    }
  },
  /** A setting's scenario and still, fetched once. */
  async scene(setting) {
    if (!scenes.has(setting)) scenes.set(setting, await api.get(`/api/scenarios/${setting}`));
    return scenes.get(setting);
  },
  /** Take ``next`` as the state without showing it (a view that moves on by itself). */
  adopt(next) {
    state = next;
  },
  async refresh() {
    page.render(await api.get(base));
  },
  /** Show ``next``, a state the server sent: its step's module renders it. */
  render(next) {
    state = next;
    document.title = state.title;
    applyTexts();
    $("study-title").textContent = state.title;
    $("error").hidden = true;
    const { kind } = state.step;
    // A score only once there are trials (an ending before them has none to show).
    if (["trial", "drive", "practice"].includes(kind) || state.step.outcome === "completed") {
      page.setScore(state.score);
    }
    const step = STEPS[kind] ?? done;
    step.render($(kind === "practice" ? "drive" : kind) ?? $("done"), state, page);
  },
};

/** Static words of the page (data-t: its text; data-t-label: its accessible name). */
function applyTexts() {
  document.documentElement.lang = state.texts.lang || "en";
  for (const el of document.querySelectorAll("[data-t]")) el.textContent = page.T(el.dataset.t);
  for (const el of document.querySelectorAll("[data-t-label]")) el.setAttribute("aria-label", page.T(el.dataset.tLabel));
  setCarLabel(page.T("car_label"));
}

for (const step of new Set(Object.values(STEPS))) step.bind?.(page);
page.refresh().catch(page.fail);
