// The instructions: the study's text and a still picture of each setting.

import { Scene } from "../scene.js";

const stills = []; // the pictures, redrawn on resize

/** @param {HTMLElement} section @param {any} state @param {any} page */
export function render(section, state, page) {
  const { $, T } = page;
  $("instructions-text").textContent = state.content.text;
  const box = $("scenes");
  box.replaceChildren();
  stills.length = 0;
  page.show("instructions");
  for (const setting of state.content.settings) {
    const { scenario, still } = state.content.scenes[setting];
    const figure = document.createElement("figure");
    const canvas = document.createElement("canvas");
    canvas.setAttribute("role", "img");
    canvas.setAttribute("aria-label", T("still_label", { setting: page.title(setting, scenario) }));
    const caption = document.createElement("figcaption");
    caption.textContent = T("still_caption", { setting: page.title(setting, scenario) });
    figure.append(canvas, caption);
    box.append(figure);
    const drawn = new Scene(canvas, scenario);
    drawn.draw(still);
    stills.push(drawn);
  }
}

/** @param {any} page */
export function bind(page) {
  page.$("instructions-done").addEventListener("click", () =>
    page.write("instructions", "instructions").then((s) => s && page.render(s)).catch(page.fail),
  );
  window.addEventListener("resize", () => {
    for (const s of stills) s.draw(s.frame);
  });
}
