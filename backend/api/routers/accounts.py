"""Sign-up, log-in and log-out (session cookie + CSRF token), changing one's password,
signing out everywhere, API tokens."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response, status

from backend.api import client_address
from backend.api.deps import SESSION_COOKIE, CurrentUser, PlainText, SessionDep, SettingsDep
from backend.api.schemas.accounts import (
    LoginIn,
    PasswordChangeIn,
    SessionOut,
    SignedOutOut,
    SignOutEverywhereIn,
    SignupIn,
    StatusOut,
    TeamBrief,
    TokenIn,
    TokenOut,
    TokenPage,
    UserOut,
)
from backend.api.schemas.errors import ERROR_RESPONSES
from backend.db.models import User
from backend.services import auth

router = APIRouter(tags=["accounts"], responses=ERROR_RESPONSES,
                   dependencies=[PlainText])


def _address(request: Request, settings) -> str:
    """The client's address (X-Forwarded-For only from PHOTOCOLLAGE_TRUSTED_PROXIES)."""
    return client_address.of_request(request, settings.trusted_proxies)


def _session_answer(session, settings, response: Response, user: User,
                    status_code: int) -> SessionOut:
    new = auth.start_session(session, settings, user)
    session.commit()
    response.status_code = status_code
    response.set_cookie(SESSION_COOKIE, new.secret, httponly=True, samesite="lax",
                        secure=settings.secure_cookies, path="/",
                        max_age=settings.session_days * 86400)
    return SessionOut(user=UserOut.of(user), csrf_token=new.csrf_token)


@router.get("/auth/status", response_model=StatusOut)
def auth_status(session: SessionDep, settings: SettingsDep) -> StatusOut:
    """Public: whether anyone has signed up (the first account is the administrator)."""
    return StatusOut(has_users=auth.user_count(session) > 0, signup=settings.signup)


@router.post("/auth/signup", response_model=SessionOut, status_code=status.HTTP_201_CREATED)
def signup(body: SignupIn, response: Response, session: SessionDep,
           settings: SettingsDep) -> SessionOut:
    """Create an account and sign in (the first account is the administrator)."""
    user = auth.signup(session, settings, email=body.email, password=body.password,
                       name=body.name, invite=body.invite)
    return _session_answer(session, settings, response, user, status.HTTP_201_CREATED)


@router.post("/auth/login", response_model=SessionOut)
def login(body: LoginIn, request: Request, response: Response, session: SessionDep,
          settings: SettingsDep) -> SessionOut:
    """Sign in with e-mail and password: a session cookie and its CSRF token."""
    user = auth.login(session, settings, email=body.email, password=body.password,
                      address=_address(request, settings))
    return _session_answer(session, settings, response, user, status.HTTP_200_OK)


@router.post("/auth/logout", status_code=status.HTTP_204_NO_CONTENT)
def logout(request: Request, session: SessionDep, me: CurrentUser) -> Response:
    """End this web session (its cookie is cleared)."""
    secret = request.cookies.get(SESSION_COOKIE)
    if secret:
        auth.end_session(session, secret)
        session.commit()
    response = Response(status_code=status.HTTP_204_NO_CONTENT)
    response.delete_cookie(SESSION_COOKIE, path="/")
    return response


@router.post("/auth/password", status_code=status.HTTP_204_NO_CONTENT)
def change_password(body: PasswordChangeIn, request: Request, session: SessionDep,
                    settings: SettingsDep, me: CurrentUser) -> Response:
    """Set a new password (the current one is needed and counts against the log-in
    limits); every other session of the account ends, this one stays signed in."""
    auth.change_password(session, settings, me, current=body.current_password,
                         new=body.new_password, address=_address(request, settings),
                         keep=request.cookies.get(SESSION_COOKIE) if me.via == "session"
                         else None)
    session.commit()
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post("/auth/logout-everywhere", response_model=SignedOutOut)
def logout_everywhere(response: Response, session: SessionDep, me: CurrentUser,
                      body: SignOutEverywhereIn | None = None) -> SignedOutOut:
    """End every session of the account (this one too) and, with ``revoke_tokens``,
    revoke every API token."""
    ended = auth.end_sessions(session, me.user_id)
    revoked = auth.revoke_tokens(session, me.user_id) if body and body.revoke_tokens else 0
    session.commit()
    response.delete_cookie(SESSION_COOKIE, path="/")
    return SignedOutOut(sessions_ended=ended, tokens_revoked=revoked)


@router.get("/auth/me", response_model=SessionOut)
def me(session: SessionDep, me: CurrentUser) -> SessionOut:
    """Who I am: my account, my teams and roles, the session's CSRF token."""
    user = session.get(User, me.user_id)
    teams = [TeamBrief(id=t.id, name=t.name, role=role) for t, role in auth.teams_of(session, me)]
    return SessionOut(user=UserOut.of(user), csrf_token=me.csrf_token, teams=teams)


@router.post("/tokens", response_model=TokenOut, status_code=status.HTTP_201_CREATED)
def create_token(body: TokenIn, session: SessionDep, me: CurrentUser) -> TokenOut:
    """Create an API token for scripts; its secret is in this answer only.

    Read-write unless ``read_only``; send it as ``Authorization: Bearer pct_...``."""
    row, secret = auth.create_token(session, me, name=body.name, read_only=body.read_only,
                                    expires_in_days=body.expires_in_days)
    session.commit()
    return TokenOut.of(row, secret)


@router.get("/tokens", response_model=TokenPage)
def list_tokens(session: SessionDep, me: CurrentUser) -> TokenPage:
    """My API tokens (prefix, rights, last use, expiry), without their secrets."""
    return TokenPage(items=[TokenOut.of(t) for t in auth.list_tokens(session, me)])


@router.delete("/tokens/{token_id}", status_code=status.HTTP_204_NO_CONTENT)
def revoke_token(token_id: str, session: SessionDep, me: CurrentUser) -> Response:
    """Revoke one of my API tokens: it stops working at once."""
    auth.revoke_token(session, me, token_id)
    session.commit()
    return Response(status_code=status.HTTP_204_NO_CONTENT)
