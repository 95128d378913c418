// In person: a practice drive, shown and driven as the trials' drives are.

export { render } from "./drive.js";
