// The study's words (its `texts` block, which the server sends with every state).

/** The text of ``key`` in ``texts``, its {name} places filled from ``vars``. */
export function format(texts, key, vars = {}) {
  const text = texts?.[key] ?? key;
  return text.replace(/\{(\w+)\}/g, (whole, name) => (name in vars ? String(vars[name]) : whole));
}
