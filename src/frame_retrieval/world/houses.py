"""Houses of the embedded world: rooms, furnished by room templates, objects placed with bboxes, spatial edges.

A house has about five rooms (living room, kitchen, bedrooms, bathrooms, sometimes a dining room, an office or a
hallway). Each room type has a template: which categories appear, how many on average, which sub-types, and where
(floor, against a wall, on a wall, on the ceiling, on top of another object). Assets are drawn from the catalogue
by heavy-tailed popularity (with a mild preference for the house's style), so popular assets recur across houses;
matching sets (dining chairs around a table, twin nightstands) reuse one asset.

Coordinates: metres, z up; bbox ``center``/``size`` are (x, y, z). Edges: ``(a, "on", b)`` a rests on b;
``(a, "under", b)`` a lies under b (rugs under furniture); ``(a, "next to", b)`` both ways for close pairs in a room.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from frame_retrieval.world.catalogue import Asset

logger = logging.getLogger(__name__)

ROOM_HEIGHT = 2.7

#: raw categories that are (after the attributes synonym table) vocabulary fine categories.
VOCAB_CATEGORIES = frozenset(
    ("chair", "table", "picture", "couch", "cabinet", "ceiling_lamp", "chest_of_drawers", "mirror", "bed", "potted_plant",
     "shelves", "table_lamp", "stool", "curtain", "counter", "wardrobe", "floor_lamp", "wall_lamp", "carpet")
)

#: Item template: (category, mean count, allowed sub-types or None, placement).
#: placement: "floor", "against" (floor, against a wall), "wall", "ceiling", "on:<cat>|<cat>" (on top of one of
#: those categories in the room), "set:<n>" (a set of n of one asset around the last placed table).
Item = tuple[str, float, tuple[str, ...] | None, str]

_TOP = "on:table|cabinet|chest_of_drawers|shelves|counter"

ROOM_TEMPLATES: dict[str, tuple[Item, ...]] = {
    "living_room": (
        ("couch", 1.5, None, "against"), ("chair", 0.9, ("armchair", "lounge chair", "accent chair"), "floor"),
        ("table", 1.0, ("coffee table",), "floor"), ("table", 0.7, ("side table", "console table"), "floor"),
        ("carpet", 1.5, ("area rug", "round rug"), "floor"), ("picture", 2.3, ("framed print", "large canvas", "framed poster", "gallery panel"), "wall"),
        ("picture", 0.4, ("small photo frame",), _TOP), ("ceiling_lamp", 1.0, None, "ceiling"), ("floor_lamp", 0.75, None, "floor"),
        ("table_lamp", 0.6, None, "on:table|cabinet|shelves"), ("curtain", 0.75, None, "wall"), ("potted_plant", 0.8, None, "floor"),
        ("shelves", 0.75, None, "against"), ("cabinet", 0.6, ("media console", "sideboard", "display cabinet"), "against"),
        ("mirror", 0.3, ("wall mirror", "round mirror"), "wall"), ("wall_lamp", 0.12, None, "wall"), ("ottoman", 0.25, None, "floor"),
        ("stool", 0.05, None, "floor"), ("tv", 0.8, None, "on:cabinet|table"), ("cushion", 2.5, ("throw pillow", "bolster"), "on:couch|chair"),
        ("vase", 1.0, None, _TOP), ("book", 2.2, None, "on:shelves|table"), ("clock", 0.3, None, "wall"), ("candle", 0.6, None, _TOP),
        ("figurine", 1.2, None, _TOP), ("speaker", 0.35, None, _TOP), ("basket", 0.35, None, "floor"), ("box", 0.3, None, "on:shelves"),
        ("blanket", 0.35, None, "on:couch"), ("radiator", 0.2, None, "wall"), ("potted_plant", 0.3, ("small succulent",), _TOP),
        ("table", 0.25, ("dining table",), "floor"), ("chair", 0.25, ("dining chair",), "set:4"),
    ),
    "kitchen": (
        ("counter", 0.75, None, "against"), ("cabinet", 1.4, ("kitchen wall cabinet", "base cabinet"), "against"),
        ("chair", 0.3, ("dining chair",), "floor"), ("stool", 0.35, ("bar stool",), "floor"), ("table", 0.3, ("bistro table", "dining table"), "floor"),
        ("ceiling_lamp", 0.9, None, "ceiling"), ("picture", 0.4, None, "wall"), ("potted_plant", 0.25, ("small succulent", "leafy houseplant"), _TOP),
        ("shelves", 0.3, ("wall shelf",), "wall"), ("carpet", 0.35, ("runner rug",), "floor"), ("curtain", 0.2, ("cafe curtain",), "wall"),
        ("wall_lamp", 0.08, None, "wall"), ("refrigerator", 0.95, None, "against"), ("oven", 0.8, None, "against"),
        ("microwave", 0.6, None, "on:counter|cabinet"), ("dishwasher", 0.4, None, "against"), ("sink", 0.25, ("vessel basin",), "on:counter"),
        ("bowl", 1.3, None, "on:counter|table"), ("bottle", 1.6, None, "on:counter|table|shelves"), ("cup", 1.3, None, "on:counter|table|shelves"),
        ("plate", 0.9, None, "on:counter|table"), ("kitchen_appliance", 1.3, None, "on:counter"), ("cookware", 0.7, None, "on:counter|oven"),
        ("trash_can", 0.6, None, "floor"), ("clock", 0.25, None, "wall"), ("vase", 0.2, None, "on:table|counter"),
        ("serving_cart", 0.12, None, "floor"), ("washing_machine", 0.2, None, "against"), ("radiator", 0.15, None, "wall"),
        ("figurine", 0.2, ("decorative bowl",), "on:counter|table"),
    ),
    "bedroom": (
        ("bed", 1.25, None, "against"), ("chest_of_drawers", 1.15, None, "against"),
        ("cabinet", 0.45, ("nightstand",), "floor"), ("wardrobe", 0.75, None, "against"), ("table_lamp", 0.65, ("bedside lamp", "desk lamp"), "on:cabinet|chest_of_drawers|table"),
        ("ceiling_lamp", 0.6, None, "ceiling"), ("carpet", 0.95, ("area rug", "round rug"), "floor"), ("picture", 1.3, None, "wall"),
        ("picture", 0.2, ("small photo frame",), "on:chest_of_drawers|cabinet|shelves"), ("curtain", 0.5, None, "wall"),
        ("mirror", 0.45, ("wall mirror", "full-length mirror", "round mirror"), "wall"), ("chair", 0.3, ("accent chair", "armchair", "office chair"), "floor"),
        ("potted_plant", 0.3, None, "floor"), ("shelves", 0.35, None, "against"), ("floor_lamp", 0.2, None, "floor"),
        ("wall_lamp", 0.18, None, "wall"), ("bench", 0.15, ("end-of-bed bench",), "floor"), ("table", 0.3, ("side table", "desk"), "floor"),
        ("cushion", 2.2, ("bed pillow", "throw pillow"), "on:bed"), ("book", 0.8, None, "on:shelves|cabinet|chest_of_drawers"),
        ("clock", 0.25, None, "on:cabinet|chest_of_drawers"), ("vase", 0.3, None, "on:chest_of_drawers|shelves"),
        ("figurine", 0.5, None, "on:chest_of_drawers|shelves|cabinet"), ("box", 0.35, None, "on:shelves|chest_of_drawers|wardrobe"),
        ("basket", 0.25, None, "floor"), ("laptop", 0.12, None, "on:table|bed"), ("tv", 0.2, None, "wall"), ("blanket", 0.4, None, "on:bed"),
        ("toy", 0.45, None, "floor"), ("radiator", 0.2, None, "wall"), ("candle", 0.2, None, "on:chest_of_drawers|cabinet"),
    ),
    "bathroom": (
        ("mirror", 0.85, ("vanity mirror", "wall mirror", "round mirror"), "wall"), ("cabinet", 0.45, ("bathroom vanity cabinet",), "against"),
        ("carpet", 0.55, ("bath mat",), "floor"), ("toilet", 0.6, None, "against"), ("sink", 0.45, ("pedestal sink", "wall basin"), "against"),
        ("bathtub", 0.28, None, "against"), ("shower", 0.17, None, "against"), ("towel", 1.5, None, "wall"),
        ("bottle", 1.4, ("soap dispenser",), "on:cabinet|sink|bathtub"), ("potted_plant", 0.12, ("small succulent",), "on:cabinet"),
        ("picture", 0.25, None, "wall"), ("shelves", 0.2, ("wall shelf",), "wall"), ("wall_lamp", 0.18, None, "wall"),
        ("ceiling_lamp", 0.5, None, "ceiling"), ("basket", 0.3, ("laundry basket",), "floor"), ("trash_can", 0.35, None, "floor"),
        ("candle", 0.2, None, "on:cabinet|bathtub"), ("curtain", 0.15, ("sheer curtain",), "wall"), ("washing_machine", 0.1, None, "against"),
        ("stool", 0.05, ("step stool",), "floor"), ("radiator", 0.2, None, "wall"),
    ),
    "dining_room": (
        ("table", 1.0, ("dining table",), "floor"), ("chair", 1.0, ("dining chair",), "set:4"), ("carpet", 0.5, ("area rug",), "floor"),
        ("ceiling_lamp", 1.0, ("chandelier", "pendant light"), "ceiling"), ("picture", 1.5, None, "wall"),
        ("cabinet", 0.5, ("sideboard", "display cabinet"), "against"), ("potted_plant", 0.4, None, "floor"), ("vase", 1.0, None, "on:table|cabinet"),
        ("bowl", 0.6, None, "on:table"), ("candle", 0.8, None, "on:table|cabinet"), ("curtain", 0.5, None, "wall"),
        ("plate", 1.2, None, "on:table"), ("cup", 0.6, None, "on:table"), ("mirror", 0.2, None, "wall"), ("wall_lamp", 0.15, None, "wall"),
        ("serving_cart", 0.2, None, "floor"), ("bottle", 0.5, None, "on:table|cabinet"),
    ),
    "office": (
        ("table", 1.0, ("desk",), "against"), ("chair", 1.0, ("office chair",), "floor"), ("shelves", 1.0, ("bookcase", "wall shelf"), "against"),
        ("cabinet", 0.5, ("base cabinet", "display cabinet"), "against"), ("table_lamp", 0.6, ("desk lamp",), "on:table"),
        ("picture", 1.0, None, "wall"), ("carpet", 0.4, None, "floor"), ("potted_plant", 0.5, None, "floor"), ("laptop", 0.7, None, "on:table"),
        ("book", 2.5, None, "on:shelves|table"), ("box", 0.5, None, "on:shelves"), ("ceiling_lamp", 0.6, None, "ceiling"),
        ("trash_can", 0.4, None, "floor"), ("speaker", 0.3, None, "on:table|shelves"), ("floor_lamp", 0.2, None, "floor"),
        ("curtain", 0.3, None, "wall"), ("figurine", 0.3, None, "on:shelves|table"), ("cup", 0.3, None, "on:table"),
    ),
    "hallway": (
        ("carpet", 1.0, ("runner rug", "doormat"), "floor"), ("picture", 1.5, None, "wall"), ("mirror", 0.5, None, "wall"),
        ("bench", 0.4, ("entryway bench",), "against"), ("cabinet", 0.4, ("shoe cabinet",), "against"), ("wall_lamp", 0.5, None, "wall"),
        ("ceiling_lamp", 0.7, None, "ceiling"), ("potted_plant", 0.4, None, "floor"), ("coat_rack", 0.5, None, "against"),
        ("basket", 0.3, None, "floor"), ("table", 0.3, ("console table",), "against"), ("vase", 0.3, None, "on:table|cabinet"),
    ),
}

#: Per-category multipliers on the template means, set once so that per-house category frequencies land near
#: the paper's validation positive counts (HSSD homes: about 46% of objects in the 19 vocabulary categories, the
#: rest small decor, kitchenware, appliances and bathroom fixtures). Categories not listed keep 1.0.
RATE_SCALE: dict[str, float] = {
    "table": 1.45, "carpet": 1.25, "couch": 1.43, "chest_of_drawers": 1.43, "curtain": 0.75, "ceiling_lamp": 0.81,
    "cabinet": 0.89, "potted_plant": 0.84, "mirror": 0.88, "table_lamp": 1.2, "floor_lamp": 1.3, "wardrobe": 1.2,
    "counter": 1.18, "bed": 1.12, "toilet": 0.83, "sink": 0.83, "bathtub": 0.83, "shower": 0.83,
    "cushion": 1.0, "book": 1.1, "cup": 1.2, "bottle": 1.2, "plate": 1.2, "candle": 1.2, "figurine": 1.4, "bowl": 1.2,
    "towel": 1.4, "blanket": 1.4, "radiator": 3.0, "refrigerator": 1.0, "bench": 3.0, "ottoman": 2.5, "coat_rack": 3.0,
}
#: Multiplier for out-of-vocabulary distractor categories not listed in :data:`RATE_SCALE`.
OOV_RATE_SCALE = 2.35

#: (room type, base count, probability of one more); the mean is about 5.25 rooms per house.
ROOM_PLAN: tuple[tuple[str, int, float], ...] = (
    ("living_room", 1, 0.0),
    ("kitchen", 1, 0.0),
    ("bedroom", 1, 0.6),
    ("bathroom", 1, 0.12),
    ("dining_room", 0, 0.3),
    ("office", 0, 0.15),
    ("hallway", 0, 0.1),
)

#: Categories hung on a wall: (z of the centre above the floor, mean).
_WALL_HEIGHT: dict[str, float] = {
    "picture": 1.5, "mirror": 1.45, "clock": 1.7, "wall_lamp": 1.8, "towel": 1.1, "shelves": 1.6, "tv": 1.3, "radiator": 0.4,
    "cabinet": 1.8,
}


@dataclass
class Placed:
    """One placed object of a house (before perception).

    Attributes:
        object_id: unique within the house.
        asset: the catalogue asset.
        room_id: the room it is in.
        center: bbox centre (x, y, z), z up.
        size: bbox extent (x, y, z).
        placement: "floor", "against", "wall", "ceiling" or "on".
        parent: the object it rests on, for placement "on".
    """

    object_id: str
    asset: Asset
    room_id: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    placement: str
    parent: str | None = None


@dataclass
class House:
    """A generated house: rooms (id, type, rectangle), placed objects and edges."""

    house_id: str
    style: str
    rooms: list[tuple[str, str, tuple[float, float, float, float]]] = field(default_factory=list)
    objects: list[Placed] = field(default_factory=list)
    edges: list[tuple[str, str, str]] = field(default_factory=list)


class AssetPicker:
    """Draws assets of a category (optionally restricted to sub-types) by popularity x style preference."""

    def __init__(self, assets: list[Asset], style_boost: float = 2.0) -> None:
        self.by_cat: dict[str, list[Asset]] = {}
        for a in assets:
            self.by_cat.setdefault(a.category, []).append(a)
        self.style_boost = style_boost

    def pick(self, rng: np.random.Generator, category: str, subtypes: tuple[str, ...] | None, style: str) -> Asset:
        pool = self.by_cat[category]
        if subtypes:
            sub = [a for a in pool if a.subtype in subtypes]
            pool = sub or pool
        w = np.array([a.popularity * (self.style_boost if a.style == style else 1.0) for a in pool], dtype=np.float64)
        return pool[int(rng.choice(len(pool), p=w / w.sum()))]


def rate_scale(category: str) -> float:
    """The multiplier applied to a category's template means (see :data:`RATE_SCALE`)."""
    if category in RATE_SCALE:
        return RATE_SCALE[category]
    return 1.0 if category in VOCAB_CATEGORIES else OOV_RATE_SCALE


def _bbox_size(asset: Asset, rotate: bool) -> tuple[float, float, float]:
    w, d, h = asset.dims
    return (d, w, h) if rotate else (w, d, h)


def _wall_spot(
    rng: np.random.Generator, asset: Asset, category: str, placement: str, rect: tuple[float, float, float, float]
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(center, size) of an object hung on (``"wall"``) or standing against (``"against"``) a random wall."""
    x0, y0, wx, wy = rect
    side = int(rng.integers(4))  # 0: y=y0, 1: y=y0+wy, 2: x=x0, 3: x=x0+wx
    rotate = side >= 2
    size = _bbox_size(asset, rotate)
    if placement == "wall":
        zc = min(_WALL_HEIGHT.get(category, 1.5), ROOM_HEIGHT - size[2] / 2 - 0.05)
        if category == "curtain":
            zc = ROOM_HEIGHT - 0.1 - size[2] / 2
        zc = max(zc, size[2] / 2)
    else:
        zc = size[2] / 2
    if side < 2:
        cx = x0 + float(rng.uniform(size[0] / 2, max(size[0] / 2, wx - size[0] / 2)))
        cy = y0 + size[1] / 2 if side == 0 else y0 + wy - size[1] / 2
    else:
        cy = y0 + float(rng.uniform(size[1] / 2, max(size[1] / 2, wy - size[1] / 2)))
        cx = x0 + size[0] / 2 if side == 2 else x0 + wx - size[0] / 2
    return (cx, cy, zc), size


def _place_room(
    rng: np.random.Generator,
    house: House,
    room_id: str,
    room_type: str,
    rect: tuple[float, float, float, float],
    picker: AssetPicker,
) -> None:
    x0, y0, wx, wy = rect
    placed_here: list[Placed] = []
    last_table: Placed | None = None

    def new_id() -> str:
        return f"o{len(house.objects):03d}"

    def add(p: Placed) -> Placed:
        house.objects.append(p)
        placed_here.append(p)
        return p

    for category, mean, subtypes, placement in ROOM_TEMPLATES[room_type]:
        if placement.startswith("set:"):
            if last_table is None or rng.random() > mean:
                continue
            n = int(placement.split(":")[1]) + int(rng.integers(-1, 3))
            asset = picker.pick(rng, category, subtypes, house.style)
            tcx, tcy, _ = last_table.center
            tsx, tsy, _ = last_table.size
            for k in range(max(2, n)):
                ang = 2 * np.pi * k / max(2, n)
                cx = float(np.clip(tcx + np.cos(ang) * (tsx / 2 + 0.3), x0 + 0.2, x0 + wx - 0.2))
                cy = float(np.clip(tcy + np.sin(ang) * (tsy / 2 + 0.3), y0 + 0.2, y0 + wy - 0.2))
                size = _bbox_size(asset, bool(rng.random() < 0.5))
                add(Placed(new_id(), asset, room_id, (cx, cy, size[2] / 2), size, "floor"))
            continue
        count = int(rng.poisson(mean * rate_scale(category)))
        if count == 0:
            continue
        # matching pieces (twin nightstands, a pair of armchairs) share one asset half the time
        shared = picker.pick(rng, category, subtypes, house.style) if count > 1 and rng.random() < 0.5 else None
        for _ in range(count):
            asset = shared or picker.pick(rng, category, subtypes, house.style)
            if placement.startswith("on:"):
                parents = [p for p in placed_here if p.asset.category in placement[3:].split("|") and p.placement != "on"]
                if not parents:
                    continue
                par = parents[int(rng.integers(len(parents)))]
                size = _bbox_size(asset, bool(rng.random() < 0.5))
                pcx, pcy, pcz = par.center
                psx, psy, psz = par.size
                cx = pcx + float(rng.uniform(-0.5, 0.5)) * max(psx - size[0], 0.0)
                cy = pcy + float(rng.uniform(-0.5, 0.5)) * max(psy - size[1], 0.0)
                add(Placed(new_id(), asset, room_id, (cx, cy, pcz + psz / 2 + size[2] / 2), size, "on", par.object_id))
                continue
            if placement == "ceiling":
                size = _bbox_size(asset, False)
                cx, cy = x0 + float(rng.uniform(0.25, 0.75)) * wx, y0 + float(rng.uniform(0.25, 0.75)) * wy
                add(Placed(new_id(), asset, room_id, (cx, cy, ROOM_HEIGHT - size[2] / 2), size, "ceiling"))
                continue
            if placement in ("wall", "against"):
                center, size = _wall_spot(rng, asset, category, placement, rect)
                p = add(Placed(new_id(), asset, room_id, center, size, placement))
                if category == "table":
                    last_table = p
                continue
            # floor
            size = _bbox_size(asset, bool(rng.random() < 0.5))
            cx = x0 + float(rng.uniform(min(size[0] / 2, wx / 2), max(wx / 2, wx - size[0] / 2)))
            cy = y0 + float(rng.uniform(min(size[1] / 2, wy / 2), max(wy / 2, wy - size[1] / 2)))
            p = add(Placed(new_id(), asset, room_id, (cx, cy, size[2] / 2), size, "floor"))
            if category == "table":
                last_table = p


def _edges(house: House, max_next: int = 3, gap: float = 0.5) -> list[tuple[str, str, str]]:
    edges: list[tuple[str, str, str]] = []
    for p in house.objects:
        if p.placement == "on" and p.parent is not None:
            edges.append((p.object_id, "on", p.parent))
    by_room: dict[str, list[Placed]] = {}
    for p in house.objects:
        by_room.setdefault(p.room_id, []).append(p)
    for objs in by_room.values():
        carpets = [p for p in objs if p.asset.category == "carpet"]
        standing = [p for p in objs if p.placement in ("floor", "against") and p.asset.category != "carpet"]
        for c in carpets:
            for s in standing:
                if abs(s.center[0] - c.center[0]) < c.size[0] / 2 and abs(s.center[1] - c.center[1]) < c.size[1] / 2:
                    edges.append((c.object_id, "under", s.object_id))
        ground = [p for p in objs if p.placement in ("floor", "against", "wall") and p.asset.category != "carpet"]
        for a in ground:
            cands: list[tuple[float, str]] = []
            for b in ground:
                if b is a:
                    continue
                gx = abs(a.center[0] - b.center[0]) - (a.size[0] + b.size[0]) / 2
                gy = abs(a.center[1] - b.center[1]) - (a.size[1] + b.size[1]) / 2
                g = max(gx, gy, 0.0)
                if g < gap:
                    cands.append((round(g, 6), b.object_id))
            for _, oid in sorted(cands)[:max_next]:
                edges.append((a.object_id, "next to", oid))
    return edges


def generate_house(rng: np.random.Generator, house_id: str, picker: AssetPicker, styles: tuple[str, ...]) -> House:
    """Generate one house: rooms from :data:`ROOM_PLAN`, furnished by :data:`ROOM_TEMPLATES`, with edges.

    Returns:
        the house; object ids are ``o000``, ``o001``, ... in placement order, room ids ``<type>_<k>``.
    """
    house = House(house_id=house_id, style=styles[int(rng.integers(len(styles)))])
    room_types: list[str] = []
    for rtype, base, p_more in ROOM_PLAN:
        n = base + int(rng.random() < p_more)
        room_types.extend([rtype] * n)
    counters: dict[str, int] = {}
    for i, rtype in enumerate(room_types):
        k = counters.get(rtype, 0)
        counters[rtype] = k + 1
        wx = float(rng.uniform(2.5, 3.5)) if rtype in ("bathroom", "hallway") else float(rng.uniform(3.2, 6.0))
        wy = float(rng.uniform(2.0, 3.0)) if rtype == "hallway" else float(rng.uniform(3.0, 5.0))
        x0 = (i // 2) * 6.2
        y0 = 0.0 if i % 2 == 0 else 5.2
        rect = (round(x0, 3), y0, round(wx, 3), round(wy, 3))
        room_id = f"{rtype}_{k}"
        house.rooms.append((room_id, rtype, rect))
        _place_room(rng, house, room_id, rtype, rect, picker)
    house.edges = _edges(house)
    return house
