// The study link's page. Opening the link (a GET) stores nothing, so link previews,
// mail scanners and crawlers use up no arrival; this script starts the participant
// (or resumes them, by the recruitment ids the link carries) with a POST, then goes
// on to their own page.

const $ = (id) => document.getElementById(id);
const study = decodeURIComponent(location.pathname.split("/")[2] || "");

function only(id) {
  for (const name of ["starting", "elsewhere", "unavailable", "failed"]) $(name).hidden = name !== id;
}

function unavailable(body) {
  // The headings come in the study's words, on the element (the server filled them in).
  const heading = $("unavailable-heading");
  heading.textContent = heading.dataset[body.reason] || body.reason;
  $("unavailable-text").textContent = body.detail;
  const exit = body.exit || {};
  $("exit-code-box").hidden = !exit.code;
  $("exit-code").textContent = exit.code || "";
  $("exit-link-box").hidden = !exit.redirect_url;
  if (exit.redirect_url) $("exit-link").href = exit.redirect_url;
  only("unavailable");
}

async function begin() {
  only("starting");
  const params = Object.fromEntries(new URLSearchParams(location.search));
  let response;
  try {
    response = await fetch(`/api/studies/${encodeURIComponent(study)}/start`, {
      method: "POST",
      headers: { "content-type": "application/json", accept: "application/json" },
      body: JSON.stringify({ params }),
      cache: "no-store",
    });
  } catch {
    $("failed-text").textContent = $("failed-text").dataset.connection;
    only("failed");
    return;
  }
  const body = await response.json().catch(() => ({}));
  if (response.ok) location.replace(`/p/${encodeURIComponent(body.token)}`);
  else if (response.status === 409) only("elsewhere");
  else if (response.status === 403 && body.reason) unavailable(body);
  else {
    $("failed-text").textContent = body.detail || `The server answered ${response.status}.`;
    only("failed");
  }
}

$("retry").addEventListener("click", () => begin());
// A page being prerendered, or opened in a background tab, waits until someone looks at it.
if (document.visibilityState === "visible") begin();
else {
  const once = () => {
    if (document.visibilityState !== "visible") return;
    document.removeEventListener("visibilitychange", once);
    begin();
  };
  document.addEventListener("visibilitychange", once);
}
