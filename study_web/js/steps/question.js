// A qualifying question: its options, and after a wrong answer its feedback and the tries left.

/** @param {HTMLElement} section @param {any} state @param {any} page */
export function render(section, state, page) {
  const { $, T } = page;
  const { content, step } = state;
  $("question-text").textContent = content.text;
  $("question-options").replaceChildren(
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
  page.show("question");
}

/** @param {any} page */
export function bind(page) {
  page.$("question-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const picked = new FormData(event.target).get("answer");
    if (picked === null) return;
    const { step, content } = page.state;
    const key = `answer:${content.id}:${step.attempts_left ?? "first"}`;
    page
      .write(key, "answer", { question: content.id, answer: picked })
      .then((r) => r && page.render(r.state))
      .catch(page.fail);
  });
}
