// The end: why the journey ended (the outcome), the debrief for those who completed, and
// the exit (a completion code, and/or the recruiter's link, followed after a moment).

const ENDINGS = {
  completed: { heading: "completed_heading", text: (page, content) => content.debrief },
  "screened-out": { heading: "screened_out_heading", text: (page) => page.T("screened_out_text") },
  unsupported: {
    heading: "unsupported_heading",
    text: (page, content, step) =>
      page.T("unsupported_text", { shortfalls: list(page, step.shortfalls || []) }),
  },
  withdrawn: { heading: "declined_heading", text: (page) => page.T("declined_text") },
  full: { heading: "full_heading", text: (page) => page.T("full_after_questions") },
};

/** "a, b and c" in the study's language. */
function list(page, items) {
  try {
    return new Intl.ListFormat(page.state.texts.lang || "en", { type: "conjunction" }).format(items);
  } catch {
    return items.join("; ");
  }
}

/** @param {HTMLElement} section @param {any} state @param {any} page */
export function render(section, state, page) {
  const { $, T } = page;
  const { content, step } = state;
  const ending = ENDINGS[step.outcome] || ENDINGS.completed;
  $("done-heading").textContent = T(ending.heading);
  $("done-text").textContent = ending.text(page, content, step);
  $("done").dataset.outcome = step.outcome;
  $("done-code").hidden = !content.code;
  $("done-code-value").textContent = content.code || "";
  $("done-redirect").hidden = !content.redirect_url;
  if (content.redirect_url) {
    $("done-link").href = content.redirect_url;
    setTimeout(() => location.assign(content.redirect_url), 4000);
  }
  page.show("done");
}
