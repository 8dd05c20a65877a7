// Who is signed in, their teams and the chosen workspace ("personal" or a team id).
// Loaded once from /auth/me when the page opens, refreshed after anything that changes it;
// listeners (the header, the views) hear "change" on `sessionEvents`.
import { api, ApiError, setCsrfToken } from "./api.js";

const WORKSPACE_KEY = "photocollage.workspace";

/**
 * @typedef {{id: string, email: string, name: string, is_admin: boolean}} User
 * @typedef {{id: string, name: string, role: "owner"|"editor"|"viewer"}} Team
 */

/** @type {{user: User|null, teams: Team[], status: {has_users: boolean, signup: string}|null}} */
export const session = { user: null, teams: [], status: null };
export const sessionEvents = new EventTarget();

function changed() {
  sessionEvents.dispatchEvent(new Event("change"));
}

/** Read /auth/me; a 401 just means signed out. */
export async function loadSession() {
  try {
    const me = await api("/auth/me");
    setCsrfToken(me.csrf_token);
    session.user = me.user;
    session.teams = me.teams || [];
  } catch (error) {
    if (!(error instanceof ApiError) || error.status !== 401) throw error;
    setCsrfToken(null);
    session.user = null;
    session.teams = [];
  }
  changed();
  return session;
}

/** /auth/status, cached for the page's life unless `fresh`. */
export async function authStatus(fresh = false) {
  if (!session.status || fresh) session.status = await api("/auth/status");
  return session.status;
}

/** After /auth/login or /auth/signup answered: remember the token, then load the teams. */
export async function signedIn(answer) {
  setCsrfToken(answer.csrf_token);
  session.user = answer.user;
  if (session.status) session.status.has_users = true;
  await loadSession();
}

export async function logOut() {
  try {
    await api("/auth/logout", { method: "POST" });
  } finally {
    setCsrfToken(null);
    session.user = null;
    session.teams = [];
    changed();
  }
}

window.addEventListener("pc-unauthorized", () => {
  if (!session.user) return;
  session.user = null;
  session.teams = [];
  changed();
});

/** The chosen workspace: "personal" or the id of one of my teams. */
export function workspace() {
  const saved = localStorage.getItem(WORKSPACE_KEY);
  return saved && session.teams.some((t) => t.id === saved) ? saved : "personal";
}

export function setWorkspace(id) {
  localStorage.setItem(WORKSPACE_KEY, id);
  changed();
}

/** My team with this id, or undefined. */
export function team(id) {
  return session.teams.find((t) => t.id === id);
}
