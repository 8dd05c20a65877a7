"""Many collage jobs from several teams at once: all complete? fair? throughput?

The scaled-out service on loopback (``photocollage api`` and one ``photocollage
worker`` with 2 processes, Redis broker, PostgreSQL database; bench/load_harness.py).
4 users each create a team, a team library of the photos (indexed before the jobs)
and a target; then 20 small jobs are submitted as fast as one client can (team A's
five first, then B's, ...), so that both worker processes are busy and 18 jobs wait.
While they run, status reads (GET /collages/{id}) go out at a fixed rate (open loop).

Fairness is measured from the job rows (``started_at`` of each job through GET
/collages/{id}), not assumed: the order of team letters in which jobs started, when
each team's first job started, the longest run of other teams' starts a team waited
through. Throughput is collages per hour from the first submission to the last finish.

    .venv/bin/python bench/load_jobs.py [--teams 4] [--jobs-per-team 5] [--size 384]
                                        [--levels 2] [--quick] [--json]
"""

from __future__ import annotations

import argparse
import asyncio
import string
import sys
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import httpx
from common import log, report_header, summary
from load_harness import (
    LATENCY_HEADER,
    CpuMeter,
    Reader,
    account,
    add_service_arguments,
    cpu_line,
    finish_report,
    header_lines,
    latency_row,
    latency_summary,
    library_with_photos,
    open_loop,
    photo_set,
    problems_lines,
    running_service,
    unavailable,
    upload_target,
    wait_indexed,
)

WORKERS = 2
TERMINAL = ("succeeded", "failed", "cancelled")


@dataclass
class Team:
    letter: str
    headers: dict[str, str]
    team_id: str
    library_id: str
    target_id: str


def make_teams(url: str, count: int, photos, target) -> list[Team]:
    teams = []
    for letter in string.ascii_uppercase[:count]:
        headers = account(url, f"{letter.lower()}@example.com")
        with httpx.Client(base_url=url, headers=headers, timeout=30) as client:
            created = client.post("/teams", json={"name": f"Team {letter}"})
            created.raise_for_status()
        team_id = created.json()["id"]
        library = library_with_photos(url, headers, f"Library {letter}", photos, team_id=team_id)
        teams.append(Team(letter, headers, team_id, library, upload_target(url, headers, target)))
        log(f"team {letter}: {len(photos)} photos uploaded")
    return teams


async def submit_and_wait(url: str, teams: list[Team], args: argparse.Namespace
                          ) -> dict[str, Any]:
    """Submit every job (team by team), read statuses at ``args.probe_rate`` while they run,
    return the submissions, the final job rows and the status-read samples."""
    limits = httpx.Limits(max_connections=200, max_keepalive_connections=100)
    async with httpx.AsyncClient(base_url=url, timeout=30, limits=limits) as client:
        submitted: list[tuple[Team, dict[str, Any]]] = []
        refused: list[dict[str, Any]] = []
        started = time.perf_counter()
        for team in teams:
            for k in range(args.jobs_per_team):
                body = {"library_id": team.library_id, "target_id": team.target_id,
                        "preset": "balanced", "seed": k,
                        "params": {"size": args.size, "levels": args.levels}}
                answer = await client.post("/collages", json=body, headers=team.headers)
                if answer.status_code == 202:
                    submitted.append((team, answer.json()))
                else:
                    refused.append({"team": team.letter, "status": answer.status_code,
                                    "body": answer.text[:500]})
        submit_s = time.perf_counter() - started
        log(f"{len(submitted)} jobs submitted in {submit_s:.2f} s, {len(refused)} refused")
        stop, reads = asyncio.Event(), Reader(url)
        probe = asyncio.create_task(open_loop(
            reads, lambda i: (f"/collages/{submitted[i % len(submitted)][1]['id']}",
                               submitted[i % len(submitted)][0].headers),
            args.probe_rate, args.timeout, stop=stop)) if submitted else None
        deadline = time.monotonic() + args.timeout
        rows: dict[str, dict[str, Any]] = {}
        while submitted and time.monotonic() < deadline:
            for team in teams:
                page = await client.get("/collages", params={"limit": 200}, headers=team.headers)
                rows |= {job["id"]: job for job in page.json()["items"]}
            done = sum(rows.get(job["id"], job)["state"] in TERMINAL for _, job in submitted)
            if done == len(submitted):
                break
            await asyncio.sleep(1.0)
        stop.set()
        samples = await probe if probe is not None else []
        reads.close()
        final = []
        for team, job in submitted:
            answer = await client.get(f"/collages/{job['id']}", headers=team.headers)
            final.append({"team": team.letter, **answer.json()})
    return {"submit_s": submit_s, "refused": refused, "jobs": final, "samples": samples}


def _time(value: str | None) -> datetime | None:
    if value is None:
        return None
    moment = datetime.fromisoformat(value)
    return moment if moment.tzinfo else moment.replace(tzinfo=UTC)


def analyse(jobs: list[dict[str, Any]], letters: str, per_team: int) -> dict[str, Any]:
    """Completion, throughput and fairness from the job rows."""
    created = [_time(j["created_at"]) for j in jobs]
    began = sorted((_time(j["started_at"]), j["team"]) for j in jobs if j["started_at"])
    ended = [_time(j["finished_at"]) for j in jobs if j["finished_at"]]
    succeeded = [j for j in jobs if j["state"] == "succeeded"]
    t0 = min(created)
    order = "".join(team for _, team in began)
    teams: dict[str, Any] = {}
    for letter in letters:
        mine = [j for j in jobs if j["team"] == letter]
        ranks = [i for i, team in enumerate(order) if team == letter]
        gaps = [b - a - 1 for a, b in zip([-1, *ranks], ranks, strict=False)]
        waits = [(_time(j["started_at"]) - _time(j["created_at"])).total_seconds()
                 for j in mine if j["started_at"]]
        teams[letter] = {
            "jobs": len(mine), "succeeded": sum(j["state"] == "succeeded" for j in mine),
            "first_start_rank": ranks[0] + 1 if ranks else None,
            "first_start_s": min(((_time(j["started_at"]) - t0).total_seconds()
                                  for j in mine if j["started_at"]), default=None),
            "last_finish_s": max(((_time(j["finished_at"]) - t0).total_seconds()
                                  for j in mine if j["finished_at"]), default=None),
            "median_wait_s": summary(waits)["median"] if waits else None,
            "max_gap": max(gaps, default=None)}
    # round robin over the teams, with the slack of two workers racing for the next job
    rank_limit, gap_limit = len(letters) + WORKERS - 1, len(letters) + WORKERS - 2
    fair = bool(began) and all(
        t["first_start_rank"] is not None and t["first_start_rank"] <= rank_limit
        and t["max_gap"] <= gap_limit for t in teams.values())
    makespan = (max(ended) - t0).total_seconds() if ended else None
    busy = sum((_time(j["finished_at"]) - _time(j["started_at"])).total_seconds()
               for j in jobs if j["started_at"] and j["finished_at"])
    running_span = (max(ended) - began[0][0]).total_seconds() if ended and began else None
    return {
        "jobs": len(jobs), "succeeded": len(succeeded),
        "failed": [{"id": j["id"], "team": j["team"], "state": j["state"], "error": j["error"]}
                   for j in jobs if j["state"] != "succeeded"],
        "makespan_s": makespan,
        "collages_per_hour": 3600 * len(succeeded) / makespan if makespan else 0.0,
        "job_seconds": summary([(_time(j["finished_at"]) - _time(j["started_at"]))
                                .total_seconds() for j in succeeded]) if succeeded else None,
        "mean_running_jobs": busy / running_span if running_span else None,
        "workers_seen": sorted({j["worker"] for j in jobs if j["worker"]}),
        "attempts_max": max((j["attempts"] for j in jobs), default=0),
        "start_order": order, "submit_order": "".join(c * per_team for c in letters),
        "teams": teams, "fair": fair,
        "fair_rule": f"every team's first job among the first {rank_limit} starts and no team "
                     f"waiting through more than {gap_limit} other starts in a row",
    }


def markdown(report: dict[str, Any]) -> list[str]:
    result, setup = report["result"], report["setup"]
    lines = ["# Load: collage jobs from several teams at once", "", *header_lines(report),
             f"Service: `photocollage api` + `photocollage worker --concurrency {WORKERS}`, "
             "Redis broker, PostgreSQL database (the scaled-out setup), on loopback; "
             f"settings {', '.join(f'`{k}={v}`' for k, v in setup['settings'].items())}.", "",
             f"Photos: {setup['photos']}, target `{setup['target']}`; {setup['teams']} teams, "
             f"each its own library of {setup['photos_per_team']} photos (indexed in "
             f"{setup['index_s']:.1f} s before the jobs). Jobs: {setup['jobs_per_team']} per "
             f"team, `balanced`, {setup['size']} px, {setup['levels']} level(s); submitted "
             f"team by team in {report['submit_s']:.2f} s.", "", "## Completion and throughput", ""]
    job_s = result["job_seconds"]
    lines += [
        f"- Completed: **{result['succeeded']} of {result['jobs']}** succeeded"
        + (f"; refused at submission: {len(report['refused'])}" if report["refused"] else ""),
        f"- Throughput: **{result['collages_per_hour']:.0f} collages/hour** "
        f"({result['succeeded']} in {result['makespan_s'] or 0:.1f} s, first submission to "
        "last finish)",
        (f"- Job run time (started -> finished): median {job_s['median']:.1f} s, min "
         f"{job_s['min']:.1f}, max {job_s['max']:.1f}" if job_s else "- no job ran"),
        f"- Jobs running at once, on average: {result['mean_running_jobs'] or 0:.2f} "
        f"(worker processes seen: {len(result['workers_seen'])}); most attempts of a job: "
        f"{result['attempts_max']}",
        f"- CPU cores used over the run: {cpu_line(report['cpu_cores'])}"]
    for failed in result["failed"]:
        lines.append(f"  - job {failed['id']} (team {failed['team']}) {failed['state']}: "
                     f"{failed['error']}")
    for refused in report["refused"]:
        lines.append(f"  - refused (team {refused['team']}): {refused['status']} "
                     f"{refused['body']}")
    lines += ["", "## Fairness between teams", "",
              f"- Submitted: `{result['submit_order']}`",
              f"- Started:   `{result['start_order']}`",
              f"- Fair: **{'yes' if result['fair'] else 'no'}** ({result['fair_rule']})", "",
              "| team | jobs | succeeded | first start (rank) | first start s | median wait s "
              "| longest wait (other starts) | last finish s |",
              "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for letter, team in result["teams"].items():
        def num(value, digits=1):
            return "" if value is None else f"{value:.{digits}f}"
        lines.append(f"| {letter} | {team['jobs']} | {team['succeeded']} | "
                     f"{team['first_start_rank'] or ''} | {num(team['first_start_s'])} | "
                     f"{num(team['median_wait_s'])} | {team['max_gap']} | "
                     f"{num(team['last_finish_s'])} |")
    lines += ["", "Seconds count from the first job's creation; the longest wait is the "
              "most starts of other teams in a row before one of the team's jobs started "
              "(3 for a perfect round robin of 4 teams).", "",
              "## Status reads while the jobs ran", "",
              f"GET /collages/{{id}} over the jobs at {report['probe_rate']:.0f}/s, open loop "
              "(latency from the scheduled send time), from submission until every job "
              "finished:", "", LATENCY_HEADER, latency_row(report["status_reads"]), "",
              *problems_lines(report["problems"])]
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_service_arguments(parser)
    parser.add_argument("--teams", type=int, default=4)
    parser.add_argument("--jobs-per-team", type=int, default=5)
    parser.add_argument("--photos-per-team", type=int, default=None,
                        help="the first N photos (default all; 100 with --quick)")
    parser.add_argument("--size", type=int, default=384)
    parser.add_argument("--levels", type=int, default=2)
    parser.add_argument("--probe-rate", type=float, default=20.0,
                        help="status reads per second while the jobs run")
    parser.add_argument("--timeout", type=float, default=900.0,
                        help="give up waiting for the jobs after this many seconds")
    args = parser.parse_args(argv)
    if args.quick:
        args.photos_per_team = args.photos_per_team or 100
        args.size, args.levels = 256, 1
    if reason := unavailable(args):
        log(f"load_jobs: skipped, {reason}")
        return 0
    report: dict[str, Any] = report_header(quick=args.quick)
    total = args.teams * args.jobs_per_team
    settings = {"quota_jobs": str(args.jobs_per_team), "max_concurrent_jobs": str(total)}
    with running_service(args, workers=WORKERS, **settings) as service:
        photos, target, about = photo_set(args.photos, service.root)
        photos = photos[:args.photos_per_team]
        started = time.perf_counter()
        teams = make_teams(service.url, args.teams, photos, target)
        states = []
        for team in teams:
            with httpx.Client(base_url=service.url, headers=team.headers, timeout=30) as client:
                states.append(wait_indexed(client, team.library_id, timeout=args.timeout))
        index_s = time.perf_counter() - started
        log(f"libraries indexed in {index_s:.1f} s: {states}")
        meter = CpuMeter(service)
        run = asyncio.run(submit_and_wait(service.url, teams, args))
        report["cpu_cores"] = meter.cores()
    report["setup"] = {"photos": about, "target": target.name, "teams": args.teams,
                       "photos_per_team": len(photos),
                       "jobs_per_team": args.jobs_per_team, "size": args.size,
                       "levels": args.levels, "index_s": index_s, "library_states": states,
                       "settings": {f"PHOTOCOLLAGE_{k.upper()}": v for k, v in settings.items()}}
    report |= {"submit_s": run["submit_s"], "refused": run["refused"], "jobs": run["jobs"],
               "probe_rate": args.probe_rate,
               "status_reads": latency_summary(run["samples"]),
               "problems": service.problems}
    report["result"] = analyse(run["jobs"], string.ascii_uppercase[:args.teams],
                               args.jobs_per_team) if run["jobs"] else {}
    if not run["jobs"]:
        log("no job was accepted:", run["refused"])
        finish_report("load_jobs", report, [str(run["refused"])], args)
        return 1
    finish_report("load_jobs", report, markdown(report), args)
    return 0 if report["result"]["succeeded"] == total else 1


if __name__ == "__main__":
    sys.exit(main())
