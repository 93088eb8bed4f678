import { api } from "../api.js";
import { h, field, errorBox } from "../ui.js";

export const title = "Log in";

export function render(root, query, { go, onLogin }) {
  const user = h("input", { id: "login-username", name: "username", autocomplete: "username", required: true });
  const pass = h("input", { id: "login-password", name: "password", type: "password", autocomplete: "current-password", required: true });
  const msg = h("div", { "aria-live": "assertive" });
  const form = h("form", { class: "panel login", "aria-labelledby": "login-title" },
    h("h1", { id: "login-title" }, "Log in to RefBike"),
    field("User name", user), field("Password", pass), msg,
    h("button", { type: "submit", id: "login-submit" }, "Log in"));
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    msg.replaceChildren();
    try {
      const out = await api("/auth/login", { method: "POST", body: { username: user.value, password: pass.value } });
      onLogin(out.user);
      const next = query.next && !query.next.startsWith("/login") ? query.next.replace(/^\//, "") : "bicycles";
      go(next.split("?")[0], Object.fromEntries(new URLSearchParams(next.split("?")[1] || "")));
    } catch (err) { msg.append(errorBox(err)); pass.select(); }
  });
  root.append(form);
  user.focus();
  root.dataset.ready = "login";
}
