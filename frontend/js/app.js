// The single page: hash routes (#/page?key=value) -> page modules under ./pages/.
import { api } from "./api.js";
import { h, errorBox } from "./ui.js";

const PAGES = {
  login: () => import("./pages/login.js"),
  bicycles: () => import("./pages/bicycles.js"),
  bicycle: () => import("./pages/bicycle.js"),
  designer: () => import("./pages/designer.js"),
  gains: () => import("./pages/gains.js"),
  trials: () => import("./pages/trials.js"),
  trial: () => import("./pages/trial.js"),
  review: () => import("./pages/review.js"),
  diagnosis: () => import("./pages/diagnosis.js"),
  sensitivity: () => import("./pages/sensitivity.js"),
};
const NAV_OF = { bicycle: "bicycles", trial: "trials" };

export const session = { user: null };
let cleanup = null;
let routeSeq = 0;

export function parseHash() {
  const raw = location.hash.replace(/^#\/?/, "");
  const [name, qs] = raw.split("?");
  return { name: name || "bicycles", query: Object.fromEntries(new URLSearchParams(qs || "")) };
}

export function go(name, query = {}) {
  const qs = new URLSearchParams(query).toString();
  location.hash = `#/${name}${qs ? "?" + qs : ""}`;
}

function renderWho() {
  const who = document.getElementById("who");
  who.replaceChildren();
  if (session.user) {
    who.append(`${session.user.username} (${session.user.role})`,
      h("button", { type: "button", class: "secondary", id: "logout", onclick: logout }, "Log out"));
  }
}

async function logout() {
  try { await api("/auth/logout", { method: "POST" }); } catch { /* already gone */ }
  session.user = null;
  renderWho();
  go("login");
}

async function route() {
  const { name, query } = parseHash();
  const seq = ++routeSeq;
  const main = document.getElementById("main");
  if (cleanup) { try { cleanup(); } catch { /* page already gone */ } cleanup = null; }
  if (!session.user && name !== "login") {
    const res = await fetch("/api/auth/me", { credentials: "same-origin" });
    if (!res.ok) { if (seq === routeSeq) go("login", { next: location.hash.slice(1) }); return; }
    session.user = await res.json();
    renderWho();
  }
  if (seq !== routeSeq) return;
  const nav = NAV_OF[name] || name;
  for (const a of document.querySelectorAll("#nav a")) {
    if (a.getAttribute("href") === `#/${nav}`) a.setAttribute("aria-current", "page"); else a.removeAttribute("aria-current");
  }
  const load = PAGES[name];
  // each visit renders into its own container, so a superseded visit draws into a detached node
  const page = h("div", { id: "page", dataset: { page: name } });
  main.replaceChildren(page);
  if (!load) { page.append(h("h1", {}, "Not found"), h("p", {}, `No page "${name}".`)); return; }
  try {
    const mod = await load();
    if (seq !== routeSeq) return;
    document.title = `${mod.title || name} – RefBike`;
    const done = await mod.render(page, query, { session, go, onLogin });
    if (seq === routeSeq) cleanup = done || null; else done?.();
  } catch (err) {
    page.append(errorBox(err));
  }
}

function onLogin(user) {
  session.user = user;
  renderWho();
}

window.addEventListener("hashchange", route);
window.addEventListener("refbike:unauthenticated", () => {
  if (parseHash().name !== "login") { session.user = null; renderWho(); go("login"); }
});
route();
