// Consent: the study's text, and agree or decline.

/** @param {HTMLElement} section @param {any} state @param {any} page */
export function render(section, state, page) {
  page.$("consent-text").textContent = state.content.text;
  page.show("consent");
}

/** @param {any} page */
export function bind(page) {
  for (const [id, agree] of [["agree", true], ["decline", false]]) {
    page.$(id).addEventListener("click", () =>
      page.write("consent", "consent", { agree }).then((s) => s && page.render(s)).catch(page.fail),
    );
  }
}
