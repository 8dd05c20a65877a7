"""Teams, members and roles, invites, ownership, the audit log."""

from __future__ import annotations

from fastapi import APIRouter, Response, status

from backend.api.deps import CurrentUser, PlainText, SessionDep, SettingsDep
from backend.api.schemas.accounts import (
    AcceptIn,
    AcceptOut,
    AuditOut,
    AuditPage,
    InviteIn,
    InviteOut,
    MemberOut,
    RoleIn,
    TeamBrief,
    TeamIn,
    TeamOut,
    TeamPage,
    TeamUpdate,
    TransferIn,
    UserOut,
)
from backend.api.schemas.errors import ERROR_RESPONSES
from backend.api.schemas.sharing import (
    PendingInviteOut,
    PendingInvitePage,
    ShareOut,
    SharePage,
    TeamInviteOut,
    TeamInvitePage,
)
from backend.api.urls import invite_url
from backend.db.models import Role
from backend.services import audit, auth, invites, shares, teams

router = APIRouter(tags=["teams"], responses=ERROR_RESPONSES,
                   dependencies=[PlainText])


def _team_out(session, settings, me, team_id: str) -> TeamOut:
    row, role = teams.team(session, me, team_id)
    quota = teams.quota(settings, row)
    return TeamOut(id=row.id, name=row.name, role=role,
                   members=[MemberOut(user=UserOut.of(u), role=r)
                            for u, r in teams.members(session, row.id)],
                   quotas={"max_storage_bytes": quota.max_storage_bytes,
                           "max_photos": quota.max_photos,
                           "max_concurrent_jobs": quota.max_concurrent_jobs},
                   usage=teams.team_usage(session, row.id))


def _refresh(session, me):
    """The caller's roles after a change in this request."""
    from backend.db.models import User

    return auth._principal(session, session.get(User, me.user_id), csrf_token=me.csrf_token,
                           via=me.via)


@router.post("/teams", response_model=TeamOut, status_code=status.HTTP_201_CREATED)
def create_team(body: TeamIn, session: SessionDep, settings: SettingsDep,
                me: CurrentUser) -> TeamOut:
    """Create a team; I am its owner."""
    row = teams.create(session, me, body.name)
    session.commit()
    return _team_out(session, settings, _refresh(session, me), row.id)


@router.get("/teams", response_model=TeamPage)
def list_teams(session: SessionDep, me: CurrentUser) -> TeamPage:
    """The teams I belong to, with my role in each."""
    return TeamPage(items=[TeamBrief(id=t.id, name=t.name, role=r)
                           for t, r in auth.teams_of(session, me)])


@router.get("/teams/{team_id}", response_model=TeamOut)
def get_team(team_id: str, session: SessionDep, settings: SettingsDep,
             me: CurrentUser) -> TeamOut:
    """A team: its members and roles, quotas and usage."""
    return _team_out(session, settings, me, team_id)


@router.patch("/teams/{team_id}", response_model=TeamOut)
def update_team(team_id: str, body: TeamUpdate, session: SessionDep, settings: SettingsDep,
                me: CurrentUser) -> TeamOut:
    """Rename a team (owners) or set its quotas (administrators)."""
    quotas = body.model_dump(exclude={"name"}, exclude_unset=True)
    if body.name is not None:
        teams.rename(session, me, team_id, body.name)
    if quotas:
        teams.set_quotas(session, me, team_id, **quotas)
    session.commit()
    return _team_out(session, settings, me, team_id)


@router.delete("/teams/{team_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_team(team_id: str, session: SessionDep, me: CurrentUser) -> Response:
    """Delete a team (owners)."""
    teams.delete(session, me, team_id)
    session.commit()
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post("/teams/{team_id}/invites", response_model=InviteOut,
             status_code=status.HTTP_201_CREATED)
def invite(team_id: str, body: InviteIn, session: SessionDep, me: CurrentUser) -> InviteOut:
    """A link (no ``email``) or an invite addressed to ``email``: the same answer whether
    or not the address has an account; its holder accepts it (``GET /invites``)."""
    if body.email:
        row = invites.invite_email(session, me, team_id, body.email, body.role)
        session.commit()
        return InviteOut(invite={"id": row.id, "email": row.email, "role": row.role,
                                 "expires_at": row.expires_at})
    new = invites.create_link(session, me, team_id, body.role)
    session.commit()
    return InviteOut(invite={"id": new.invite.id, "token": new.token,
                             "url": invite_url(new.token),
                             "role": new.invite.role, "expires_at": new.invite.expires_at})


@router.get("/teams/{team_id}/invites", response_model=TeamInvitePage)
def team_invites(team_id: str, session: SessionDep, me: CurrentUser) -> TeamInvitePage:
    """The team's open invites (owners): addressed ones and links."""
    return TeamInvitePage(items=[TeamInviteOut.of(r)
                                 for r in invites.of_team(session, me, team_id)])


@router.delete("/teams/{team_id}/invites/{invite_id}", status_code=status.HTTP_204_NO_CONTENT)
def revoke_invite(team_id: str, invite_id: str, session: SessionDep,
                  me: CurrentUser) -> Response:
    """Revoke one of the team's open invites (owners)."""
    invites.revoke(session, me, team_id, invite_id)
    session.commit()
    return Response(status_code=status.HTTP_204_NO_CONTENT)


def _joined(session, me, row) -> AcceptOut:
    session.commit()
    role = _refresh(session, me).role(row.id)
    return AcceptOut(team=TeamBrief(id=row.id, name=row.name, role=role))


@router.post("/invites/accept", response_model=AcceptOut)
def accept_invite(body: AcceptIn, session: SessionDep, me: CurrentUser) -> AcceptOut:
    """Join a team with an invitation link's token (in the body: paths end up in logs)."""
    return _joined(session, me, invites.accept_link(session, me, body.token))


@router.get("/invites", response_model=PendingInvitePage)
def my_invites(session: SessionDep, me: CurrentUser) -> PendingInvitePage:
    """The invitations addressed to my e-mail address that I have not answered."""
    return PendingInvitePage(items=[PendingInviteOut.of(p)
                                    for p in invites.pending(session, me)])


@router.post("/invites/{invite_id}/accept", response_model=AcceptOut)
def accept_my_invite(invite_id: str, session: SessionDep, me: CurrentUser) -> AcceptOut:
    """Accept an invitation addressed to me: I join the team."""
    return _joined(session, me, invites.accept_mine(session, me, invite_id))


@router.post("/invites/{invite_id}/decline", status_code=status.HTTP_204_NO_CONTENT)
def decline_my_invite(invite_id: str, session: SessionDep, me: CurrentUser) -> Response:
    """Decline an invitation addressed to me."""
    invites.decline_mine(session, me, invite_id)
    session.commit()
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/teams/{team_id}/shares", response_model=SharePage)
def team_shares(team_id: str, session: SessionDep, me: CurrentUser) -> SharePage:
    """Libraries shared with the team; its owners also see the offers waiting for them.
    Declining or removing one: ``DELETE /libraries/{library_id}/shares/{team_id}``."""
    return SharePage(items=[ShareOut.of(v) for v in shares.into_team(session, me, team_id)])


@router.post("/teams/{team_id}/shares/{library_id}/accept", response_model=ShareOut)
def accept_share(team_id: str, library_id: str, session: SessionDep,
                 me: CurrentUser) -> ShareOut:
    """An owner of the team accepts a library offered to it."""
    shares.accept(session, me, team_id, library_id)
    session.commit()
    view = next(v for v in shares.into_team(session, me, team_id) if v.library.id == library_id)
    return ShareOut.of(view)


@router.patch("/teams/{team_id}/members/{user_id}", response_model=MemberOut)
def set_role(team_id: str, user_id: str, body: RoleIn, session: SessionDep,
             me: CurrentUser) -> MemberOut:
    """Change a member's role (owners)."""
    membership = teams.set_role(session, me, team_id, user_id, body.role)
    session.commit()
    return MemberOut(user=UserOut.of(membership.user), role=Role(membership.role))


@router.delete("/teams/{team_id}/members/{user_id}", status_code=status.HTTP_204_NO_CONTENT)
def remove_member(team_id: str, user_id: str, session: SessionDep,
                  me: CurrentUser) -> Response:
    """Remove a member from the team (owners), or leave it (myself)."""
    teams.remove_member(session, me, team_id, user_id)
    session.commit()
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post("/teams/{team_id}/transfer", response_model=TeamOut)
def transfer(team_id: str, body: TransferIn, session: SessionDep, settings: SettingsDep,
             me: CurrentUser) -> TeamOut:
    """Hand the team's ownership to another member (owners)."""
    teams.transfer(session, me, team_id, body.user_id)
    session.commit()
    return _team_out(session, settings, _refresh(session, me), team_id)


@router.get("/teams/{team_id}/audit", response_model=AuditPage)
def audit_log(team_id: str, session: SessionDep, me: CurrentUser) -> AuditPage:
    """The team's audit log: uploads, deletions, shares, roles, invites (owners)."""
    teams.team(session, me, team_id, need=Role.OWNER)
    return AuditPage(items=[AuditOut(id=e.id, user=UserOut.of(e.user) if e.user else None,
                                     action=e.action, subject_type=e.subject_type,
                                     subject_id=e.subject_id, details=e.details,
                                     created_at=e.created_at)
                            for e in audit.entries(session, team_id)])
