// In person: a live drive (practice runs and the trials), stepped by the server on its own
// clock; the page shows it and sends the wheel, the pedals or the keys.

import { Drive } from "../drive.js";

let drive = null; // made when first needed

/** @param {HTMLElement} section @param {any} state @param {any} page */
export function render(section, state, page) {
  drive ??= new Drive(
    page.token,
    (next) => (next ? afterDrive(page, next) : page.refresh().catch(page.fail)),
    (offline) => (page.$("notice").hidden = !offline),
  );
  page.show("drive");
  if (!drive.running) drive.show(state);
}

function afterDrive(page, next) {
  page.adopt(next); // the next drive the drive view goes on to itself, or the end
  page.setScore(next.score);
  if (next.step.kind === "done" || next.step.kind === "survey") page.render(next);
}
