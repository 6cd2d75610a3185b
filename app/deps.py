"""FastAPI dependencies shared by the routers: the service and the bearer-token check."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from app.errors import InvalidError
from app.service import Service

# auto_error=False: the check below answers 401 (not 403) with a message, and /docs still
# shows an "Authorize" button for the scheme.
_bearer = HTTPBearer(auto_error=False, description="the token `merit serve --token` was given")


# Both dependencies are `async def` although they do not await: FastAPI runs a plain `def`
# dependency on its threadpool, a thread hop (and GIL handover) per request for nothing.
async def get_service(request: Request) -> Service:
    """Gives the app's service."""
    service: Service = request.app.state.service
    return service


async def require_token(
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """Lets the request through when the server has no token or the caller sent the right one."""
    expected: str | None = request.app.state.settings.token
    if expected is None:
        return
    given = "" if credentials is None else credentials.credentials
    # Constant time, so the answer's timing tells nothing about how much of a guess was right.
    if credentials is None or not hmac.compare_digest(given.encode(), expected.encode()):
        raise HTTPException(
            status_code=status.HTTP_401_UNAUTHORIZED,
            detail=(
                "this server needs a token: send the header 'Authorization: Bearer TOKEN' with "
                "the token it was started with (merit serve --token or MERIT_TOKEN)"
                if credentials is None
                else "wrong token: send the token the server was started with"
            ),
            headers={"WWW-Authenticate": "Bearer"},
        )


ServiceDep = Annotated[Service, Depends(get_service)]


def refuse_unknown_query(request: Request, known: dict[str, str]) -> None:
    """Raises InvalidError naming the query parameters the operation does not take (`known`:
    name: what it is): a misspelt filter (`?stat=pending`) would otherwise be ignored quietly."""
    unknown = sorted(set(request.query_params) - set(known))
    if unknown:
        takes = ", ".join(f"{name!r} ({meaning})" for name, meaning in known.items())
        raise InvalidError(
            f"unknown query parameters {', '.join(map(repr, unknown))}; this operation takes "
            f"{takes}"
        )
