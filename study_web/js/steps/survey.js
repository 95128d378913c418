// The post-study survey: one field per item, as its kind asks.

function field(item, i) {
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

/** @param {HTMLElement} section @param {any} state @param {any} page */
export function render(section, state, page) {
  const { items } = state.content;
  page.$("survey-items").replaceChildren(...items.map(field));
  page.$("survey-form").dataset.items = JSON.stringify(items.map((it) => [it.id, it.kind]));
  page.show("survey");
}

/** @param {any} page */
export function bind(page) {
  page.$("survey-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const data = new FormData(event.target);
    const answers = {};
    for (const [id, kind] of JSON.parse(event.target.dataset.items)) {
      const value = data.get(id);
      answers[id] = value === null || value === "" ? null : kind === "number" ? Number(value) : value;
    }
    page.write("survey", "survey", { answers }).then((s) => s && page.render(s)).catch(page.fail);
  });
}
