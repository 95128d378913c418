// The requirements check before consent: measure the browser and let the server decide;
// when it fails, say what to change, then check again or leave (the only way to the exit).

import { measureFps } from "../scene.js";

/** @param {HTMLElement} section @param {any} state @param {any} page */
export function render(section, state, page) {
  if (state.content.unmet?.length) renderFailed(page);
  else run(page).catch(page.fail);
}

async function run(page) {
  const { $, T, state } = page;
  page.show("check");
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
  const answer = await page.write("check", "check", {
    width: Math.round(window.innerWidth),
    height: Math.round(window.innerHeight),
    pointer,
    keyboard: pointer === "fine", // a computer with a mouse or trackpad has keys too
    fps: Math.round(fps * 10) / 10,
  });
  if (answer) page.render(answer);
}

function renderFailed(page) {
  const { $, T, state } = page;
  page.show("check");
  $("check-heading").textContent = T("check_failed_heading");
  $("check-status").textContent = "";
  $("check-fixes").replaceChildren(
    ...state.content.shortfalls.map((text) => Object.assign(document.createElement("li"), { textContent: text })),
  );
  $("check-failed").hidden = false;
  showWindowSize(page);
  $("check-heading").focus();
}

/** The window's size now, while the participant resizes it to pass. */
function showWindowSize(page) {
  const { $, T, state } = page;
  if (!state.content.unmet?.includes("window")) return void ($("check-window").textContent = "");
  $("check-window").textContent = T("window_now", {
    width: Math.round(window.innerWidth),
    height: Math.round(window.innerHeight),
  });
}

/** @param {any} page */
export function bind(page) {
  const { $ } = page;
  $("check-again").addEventListener("click", () => {
    if (page.busy || $("check-failed").hidden) return;
    page.state.content = { requirements: page.state.content.requirements };
    run(page).catch(page.fail);
  });
  $("check-leave").addEventListener("click", () => {
    if ($("check-failed").hidden) return;
    page.write("leave", "leave").then((s) => s && page.render(s)).catch(page.fail);
  });
  window.addEventListener("resize", () => {
    if (!$("check-failed").hidden) showWindowSize(page);
  });
}
