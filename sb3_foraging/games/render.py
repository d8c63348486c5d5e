"""Rendering of one copy of a game: text (``ansi``) and a plain-NumPy image (``rgb_array``).

The image needs no font: cells are coloured squares (seat A blue, seat B red, items green with
a brightness growing with the score, items not yet spawned grey, the goal item outlined in
gold, a seat-coloured dot in the corner of the item a seat sees), a bar on top shows the step
``t / max_steps``, and two strips below show, per seat, the token sent last step and the token
it reads now as binary glyphs (filled square = 1 bit; a grey dash = nothing).
"""

from __future__ import annotations

import numpy as np

SEAT_NAMES = ("A", "B")
SEAT_COLORS = (np.array([50, 100, 230]), np.array([220, 60, 60]))
CELL = 16


def _token_text(token: int, vocab_size: int) -> str:
    return "-" if token < 0 or token >= vocab_size else str(int(token))


def _check_index(game, index: int) -> int:
    if not 0 <= index < game.num_envs:
        raise ValueError(f"index must be in [0, {game.num_envs}), got {index}")
    return int(index)


def render_ansi(game, index: int = 0) -> str:
    """Text picture of copy ``index``: grid, items (scores, spawn times), step and tokens."""
    b = _check_index(game, index)
    sem = game.semantics()
    G, V = game.grid_size, game.vocab_size
    board = [["." for _ in range(G)] for _ in range(G)]
    for n, (r, c) in enumerate(sem["item_cells"][b]):
        if sem["item_alive"][b, n]:
            board[r][c] = str(n % 10) if game.visible[b, n] else "?"
    for s, (r, c) in enumerate(sem["agent_cells"][b]):
        board[r][c] = SEAT_NAMES[s]
    status = "done" if game.done[b] else "running"
    lines = [f"{game.name} copy {b}  t={int(game.t[b])}/{game.max_steps}  {status}"]
    lines.append("   " + " ".join(str(c % 10) for c in range(G)))
    lines += [f"{r:2d} " + " ".join(row) for r, row in enumerate(board)]
    for n, (r, c) in enumerate(sem["item_cells"][b]):
        desc = [f"item {n} at ({r},{c})"]
        if game._score_obs:
            desc.append(f"score {int(sem['scores'][b, n])}")
        if game._has_spawn:
            desc.append(f"spawns at step {int(sem['spawn_times'][b, n])}")
        seers = [SEAT_NAMES[s] for s in range(2) if sem["seen_item"][b, s] == n]
        if seers and game._score_obs:
            desc.append("seen by " + ",".join(seers))
        if seers and game._has_spawn:
            desc.append("owner " + ",".join(seers))
        if sem["goal_item"][b] == n:
            desc.append("goal")
        by = sem["collected_by"][b, n]
        if not sem["item_alive"][b, n]:
            desc.append("collected" + ("" if by < 0 else f" by {'AB'[by] if by < 2 else 'both'}"))
        lines.append("  " + ", ".join(desc))
    talk = []
    for s in range(2):
        sent = _token_text(game.sent[b, s], V)
        reads = _token_text(game.delivered[b, s], V)
        role = ""
        if sem["sender"][b] >= 0:
            role = " (sender)" if sem["sender"][b] == s else " (listener)"
        talk.append(f"{SEAT_NAMES[s]}{role}: sent {sent}, reads {reads}")
    lines.append("  " + "   ".join(talk))
    return "\n".join(lines)


def _fill(img, y, x, h, w, color) -> None:
    img[y : y + h, x : x + w] = color


def _glyph(img, y, x, token: int, vocab_size: int, color) -> None:
    """Binary glyph of ``token`` (most significant bit first) at (y, x)."""
    nbits = max(1, int(np.ceil(np.log2(max(vocab_size, 2)))))
    if token < 0 or token >= vocab_size:
        _fill(img, y + 3, x, 2, nbits * 6 - 1, (150, 150, 150))
        return
    for k in range(nbits):
        bit = (int(token) >> (nbits - 1 - k)) & 1
        x0 = x + 6 * k
        _fill(img, y, x0, 5, 5, (60, 60, 60))
        _fill(img, y + 1, x0 + 1, 3, 3, color if bit else (235, 235, 235))


def render_rgb(game, index: int = 0) -> np.ndarray:
    """``(H, W, 3)`` uint8 picture of copy ``index`` (see the module docstring)."""
    b = _check_index(game, index)
    sem = game.semantics()
    G, V = game.grid_size, game.vocab_size
    pad, bar, strip = CELL // 2, 6, 12
    W = G * CELL + 2 * pad
    nbits = max(1, int(np.ceil(np.log2(max(V, 2)))))
    width = max(W, 2 * (14 + 6 * nbits))
    H = bar + W + 2 * strip
    img = np.full((H, width, 3), 255, dtype=np.uint8)
    # step bar
    frac = min(1.0, float(game.t[b]) / game.max_steps)
    _fill(img, 1, 1, bar - 2, width - 2, (220, 220, 220))
    _fill(img, 1, 1, bar - 2, int(round((width - 2) * frac)), (90, 90, 90))
    # walls and cells
    top = bar
    _fill(img, top, 0, W, W, (110, 110, 110))
    for r in range(G):
        for c in range(G):
            y, x = top + pad + r * CELL + 1, pad + c * CELL + 1
            _fill(img, y, x, CELL - 2, CELL - 2, (245, 245, 245))

    def cell_origin(r, c):
        return top + pad + r * CELL, pad + c * CELL

    scores = sem["scores"][b]
    for n, (r, c) in enumerate(sem["item_cells"][b]):
        if not sem["item_alive"][b, n]:
            continue
        y, x = cell_origin(r, c)
        if sem["goal_item"][b] == n and game._score_obs:
            _fill(img, y + 1, x + 1, CELL - 2, CELL - 2, (230, 180, 0))
        if game.visible[b, n]:
            level = scores[n] / 255.0 if game._score_obs else 0.6
            color = (20, int(70 + 185 * level), 40)
        else:
            color = (190, 190, 190)
        _fill(img, y + 3, x + 3, CELL - 6, CELL - 6, color)
        for s in range(2):
            if sem["seen_item"][b, s] == n:
                _fill(img, y + 3, x + 3 + s * (CELL - 10), 4, 4, SEAT_COLORS[s])
    for s, (r, c) in enumerate(sem["agent_cells"][b]):
        y, x = cell_origin(r, c)
        _fill(img, y + 2, x + 2, CELL - 4, CELL - 4, SEAT_COLORS[s])
        _fill(img, y + 6, x + 6, CELL - 12, CELL - 12, (255, 255, 255))
    # token strips: seat colour, sent glyph, received glyph
    for s in range(2):
        y = top + W + s * strip + 3
        _fill(img, y, 2, 6, 6, SEAT_COLORS[s])
        _glyph(img, y, 12, game.sent[b, s], V, SEAT_COLORS[s])
        _glyph(img, y, width // 2 + 2, game.delivered[b, s], V, SEAT_COLORS[1 - s])
    if game.done[b]:  # outline the picture when the episode is over
        _fill(img, 0, 0, 1, width, (0, 0, 0))
        _fill(img, H - 1, 0, 1, width, (0, 0, 0))
    return img

