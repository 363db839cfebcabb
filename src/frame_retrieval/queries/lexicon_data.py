"""The lexicon's vocabulary: surface forms of the 47 attributes and the function words that steer them.

Written from general English vocabulary knowledge (synonyms, material names, size adjectives, light
paraphrases such as "crafted from timber" or "with a reflective sheen"); it is deliberately *not* built from
the protocol's query sentences. See docs/queries.md for the decisions (rug vs carpet, lamp, desk, ...).

Phrase mini-syntax (in :data:`ATTRIBUTE_PHRASES`):

* ``"!chair"``   a concrete object noun: its plural is generated; it is ignored after spatial prepositions and
  inside "with ..." / "for ..." phrases ("the lamp *on the table*", "a shelf *for plants*").
* ``"?light"``   a noun that is only a noun at the end of a noun phrase (followed by the end of the query,
  punctuation or a function word): "a light" is lighting, "a light grey chair" is not.
* ``"~upholstered"`` a default: dropped when the query states another (positive) material ("upholstered in leather").
* ``"!chest of drawers|chests of drawers"`` gives the plural explicitly; ``"!shelves|"`` has none.

Phrases are written in normalised form: lower case, hyphens and slashes as spaces, no accents.
"""

from __future__ import annotations

from typing import Final

# ---------------------------------------------------------------------------------------------------------------
# attribute -> surface forms
# ---------------------------------------------------------------------------------------------------------------
ATTRIBUTE_PHRASES: Final[dict[str, tuple[str, ...]]] = {
    # --- fine categories (a fine category implies nothing else) ------------------------------------------------
    "cat_chair": (
        "!chair", "!armchair", "!arm chair", "!recliner", "!rocker", "!rocking chair", "!desk chair",
        "!office chair", "!dining chair", "!side chair", "!accent chair", "!lounge chair", "!easy chair",
        "!wingback", "!wingback chair", "!wing chair", "!folding chair", "!highchair", "!high chair",
    ),
    "cat_table": (
        "!table", "!coffee table", "!side table", "!end table", "!dining table",
        "!console table", "!lamp table", "!bedside table", "!night table", "!work table", "!worktable",
    ),
    "cat_picture": (
        "!picture", "!painting", "!artwork", "!art work", "!poster", "!photo", "!photograph", "!art print",
        "!framed print", "!framed picture", "!framed art", "!framed artwork", "!wall art", "!canvas print",
        "!picture frame", "!portrait", "?print", "!wall hanging", "!illustration",
    ),
    "cat_couch": (
        "!couch", "!sofa", "!settee", "!loveseat", "!love seat", "?sectional", "!chesterfield", "!divan",
        "!sofa bed", "!couch bed", "!davenport",
    ),
    "cat_cabinet": (
        "!cabinet", "!cupboard", "!sideboard", "!credenza", "!hutch", "!filing cabinet", "!file cabinet",
        "!storage cabinet", "!bedside cabinet", "!display cabinet", "!vitrine", "!curio cabinet",
    ),
    "cat_ceiling_lamp": (
        "!ceiling lamp", "!ceiling light", "!ceiling fixture", "!ceiling mounted lamp", "!ceiling mounted light",
        "!pendant lamp", "!pendant light", "?pendant", "!chandelier", "!overhead lamp", "!overhead light",
        "!hanging lamp", "!hanging light", "!flush mount light", "!ceiling luminaire",
    ),
    "cat_chest_of_drawers": (
        "!chest of drawers|chests of drawers", "!dresser", "!bureau", "!set of drawers|sets of drawers",
        "!drawer chest", "!drawer unit", "!tallboy", "!highboy", "!lowboy", "!drawer cabinet",
    ),
    "cat_mirror": (
        "!mirror", "!looking glass|looking glasses", "!wall mirror", "!vanity mirror", "!floor mirror",
        "!full length mirror", "!dressing mirror", "!hand mirror",
    ),
    "cat_bed": (
        "!bed", "!bunk bed", "!bunkbed", "!cot", "!crib", "!bedstead", "!bed frame", "!daybed", "!day bed",
        "!double bed", "!single bed", "!four poster", "!four poster bed",
    ),
    "cat_potted_plant": (
        "!potted plant", "!pot plant", "!plant in a pot|plants in pots", "!plant in a planter|plants in planters",
        "!houseplant", "!house plant", "!potted", "!planter", "!flowerpot", "!flower pot", "!plant pot",
        "!bonsai|", "!potted tree", "!potted flower", "!potted shrub",
    ),
    "cat_shelves": (
        "!shelves|", "!shelf|shelves", "!shelving|", "!shelving unit", "!bookcase", "!book case", "!bookshelf|bookshelves",
        "!book shelf|book shelves", "!etagere", "!wall shelf|wall shelves", "!display shelf|display shelves",
        "!shelf unit", "!open shelving|",
    ),
    "cat_table_lamp": (
        "!table lamp", "!desk lamp", "!bedside lamp", "!nightstand lamp", "!table light", "!desk light",
        "!reading lamp",
    ),
    "cat_stool": ("!stool", "!barstool", "!bar stool", "!footstool", "!foot stool", "!step stool", "!counter stool"),
    "cat_curtain": ("!curtain", "!drape", "!drapes|", "!curtain panel", "!window curtain", "!net curtain"),
    "cat_counter": (
        "!counter", "!countertop", "!counter top", "!worktop", "!work top", "!kitchen island", "!kitchen counter",
        "!bar counter", "!island counter", "!work surface",
    ),
    "cat_wardrobe": ("!wardrobe", "!armoire", "!clothes cabinet", "!clothes closet", "!wardrobe closet"),
    "cat_floor_lamp": (
        "!floor lamp", "!floor light", "!standing lamp", "!standard lamp", "!floor standing lamp", "!torchiere",
        "!arc lamp", "!standing light",
    ),
    "cat_wall_lamp": (
        "!wall lamp", "!wall light", "!sconce", "!wall sconce", "!wall mounted lamp", "!wall mounted light",
        "!wall fixture", "!wall luminaire",
    ),
    "cat_carpet": (
        "!carpet", "!rug", "!area rug", "!floor rug", "!mat", "!doormat", "!door mat", "!floor mat", "!bath mat",
        "!bathmat", "!runner rug", "!hallway runner",
    ),
    # --- super categories ----------------------------------------------------------------------------------------
    "super_storage_furniture": (
        "storage furniture", "storage", "storage unit", "storage piece", "!chest", "!trunk", "!locker",
        "something to store things in", "somewhere to store things", "place to store things", "for storage",
        "storage space", "piece of storage furniture", "furniture for storage", "item of storage furniture",
        "storage item",
    ),
    "super_seating_furniture": (
        "seating furniture", "seating", "!seat", "something to sit on", "somewhere to sit", "place to sit",
        "thing to sit on", "something to sit in", "for sitting", "for sitting on", "sitting furniture",
        "!bench", "!ottoman", "!pouf", "!pouffe", "!chaise", "!chaise longue", "!beanbag", "!bean bag",
        "furniture for sitting", "piece of seating furniture", "something you can sit on", "seating piece",
    ),
    "super_decor": (
        "decor", "!decoration", "!ornament", "!decorative item", "!decorative object", "!decorative piece",
        "!decorative accent", "!knick knack", "!knickknack", "?art|", "!sculpture", "!figurine", "!statue",
        "!statuette", "decor item", "decor piece", "piece of decor",
    ),
    "super_lighting": (
        "!lamp", "?light", "lights", "lighting", "!light fixture", "!lighting fixture", "!light source",
        "!luminaire", "!lantern", "source of light", "something that gives light",
        "lighting furniture", "lighting item", "!light fitting",
    ),
    "super_support_furniture": (
        "support furniture", "supporting furniture", "something to put things on", "something to place things on",
        "something to set things on", "surface to put things on", "surface to place things on",
        "piece of support furniture", "furniture for putting things on",
        # a desk is support furniture but not a table (same rule as frame_retrieval.attributes.categories)
        "!desk", "!writing desk",
    ),
    "super_floor_covering": (
        "floor covering", "floor coverings", "floor cover", "floorcovering", "covering for the floor",
        "something covering the floor", "something to cover the floor", "floor textile",
    ),
    "super_sleeping_furniture": (
        "sleeping furniture", "something to sleep on", "somewhere to sleep", "place to sleep", "for sleeping",
        "thing to sleep on", "furniture for sleeping", "something to sleep in",
    ),
    "super_plant": (
        "!plant", "greenery", "foliage", "flora", "vegetation", "!indoor plant", "!flower", "!succulent",
        "!cactus|cacti", "!fern", "?palm", "!tree", "!shrub", "!bush|bushes", "!leafy plant", "!green plant",
    ),
    "super_mirror": (
        "any mirror", "any kind of mirror", "mirror of any kind", "any sort of mirror", "any type of mirror",
    ),
    "super_curtain": (
        "!window covering", "!window treatment", "!blind", "!window blind", "!drapery|draperies",
        "!window dressing", "!window shade",
    ),
    "super_bathroom_fixtures": (
        "!bathroom fixture", "!bath fixture", "!bathroom fitting", "!plumbing fixture", "!sanitary fixture",
        "sanitary ware", "sanitaryware", "!washroom fixture", "!sink", "!basin", "!washbasin", "!wash basin",
        "!toilet", "!bathtub", "!tub", "!bath tub", "?bath|baths", "!shower", "!faucet", "?tap", "!bidet", "!urinal",
        "!lavatory|lavatories", "!vanity sink", "!shower tray", "!toilet bowl",
    ),
    # --- sizes ---------------------------------------------------------------------------------------------------
    "size_small": (
        "small", "smaller", "smallest", "tiny", "compact", "petite", "mini", "miniature", "diminutive",
        "small sized", "small scale", "little", "littler", "pint sized", "undersized", "of small size",
        "small in size", "teeny",
    ),
    "size_medium": (
        "medium", "medium sized", "medium size", "mid sized", "mid size", "midsize", "midsized", "middle sized",
        "moderately sized", "moderate sized", "of moderate size", "moderate size", "moderate in size",
        "average sized", "average size", "of average size", "regular sized", "intermediate sized",
        "intermediate size", "medium scale", "middling", "of medium size", "medium in size",
        "neither big nor small", "neither large nor small", "neither too big nor too small",
        "neither too large nor too small", "not too big and not too small", "not too big or too small",
        "not too big nor too small", "not too large and not too small", "not too large or too small",
        "not too big not too small", "not too large not too small", "in between size", "in between in size",
        "mid scale",
    ),
    "size_large": (
        "large", "larger", "largest", "big", "bigger", "biggest", "huge", "sizable", "sizeable", "oversized",
        "oversize", "giant", "gigantic", "massive", "enormous", "bulky", "jumbo", "immense", "large sized",
        "large scale", "generously sized", "of generous size", "generous size", "generously proportioned",
        "of considerable size", "considerable size", "of large size", "large in size", "big sized", "spacious",
        "hefty", "roomy",
    ),
    "size_tall": (
        "tall", "taller", "tallest", "high", "higher", "highest", "towering", "lofty", "full height",
        "floor to ceiling", "of considerable height", "of great height", "high standing", "tall standing",
        "stands tall", "standing tall", "elevated height", "great height",
    ),
    "size_low": (
        "low", "lower", "lowest", "short", "shorter", "shortest", "low slung", "low profile", "low lying",
        "low height", "squat", "stubby", "close to the ground", "low to the ground", "near the ground",
        "close to the floor", "low to the floor", "of low height", "low rise",
    ),
    "size_wide": (
        "wide", "wider", "widest", "broad", "broader", "broadest", "extra wide", "wide bodied", "long", "longer",
        "longest", "lengthy", "elongated", "expansive", "of generous width", "generous width", "generously wide",
        "of considerable width", "considerable width", "wide format", "of great width",
    ),
    # --- materials -----------------------------------------------------------------------------------------------
    "mat_metal": (
        "metal", "metals", "steel", "stainless steel", "stainless", "iron", "wrought iron", "cast iron",
        "aluminium", "aluminum", "brass", "copper", "bronze", "zinc", "titanium", "pewter", "nickel",
        "metalwork", "ironwork", "steelwork", "made of metal", "wrought", "sheet metal", "tubular steel",
    ),
    "mat_wood": (
        "wood", "wooden", "woods", "timber", "timbered", "solid wood", "hardwood", "softwood", "oak", "oaken",
        "pine", "walnut", "maple", "teak", "mahogany", "birch", "beech", "cherrywood", "cherry wood", "ash wood",
        "rosewood", "cedar", "elm", "acacia", "bamboo", "plywood", "veneer", "wood veneer", "wood grain",
        "woodgrain", "driftwood", "reclaimed wood", "lumber", "ebony wood", "wood finish",
    ),
    "mat_fabric": (
        "fabric", "fabrics", "cloth", "textile", "textiles", "~upholstered", "~upholstery", "linen", "cotton",
        "velvet", "velour", "wool", "woollen", "woolen", "tweed", "polyester", "microfiber", "microfibre",
        "chenille", "corduroy", "denim", "boucle", "fabric covered", "cloth covered", "textile covered",
        "soft furnishing", "woven fabric",
    ),
    "mat_mirror": (
        "mirrored", "mirror glass", "mirrored glass", "made of mirror", "mirror panel", "mirror panels",
        "mirrored surface", "mirror fronted", "with a mirror", "with mirror", "with mirrors", "mirror surface",
        "mirror door", "mirror doors", "mirrored front",
    ),
    "mat_leather": (
        "leather", "leathers", "faux leather", "leatherette", "pleather", "suede", "nubuck", "hide", "rawhide",
        "bonded leather", "leathern",
    ),
    "mat_rug": (
        "carpeted", "rug material", "carpet material", "rug like", "carpet like", "rug fabric", "carpet fabric",
        "made of rug", "made from rug", "made of carpet", "made from carpet", "rug texture", "carpet texture",
        "rug textured", "carpet textured", "rug covered", "carpet covered", "covered in carpet",
        "covered with carpet", "covered in rug", "covered with rug", "shag", "shaggy", "shag pile", "carpeting",
        "rug weave", "carpet weave",
    ),
    "mat_ceramic": (
        "ceramic", "ceramics", "porcelain", "stoneware", "earthenware", "terracotta", "terra cotta", "clay",
        "fired clay", "vitreous china", "fine china", "bone china", "tile", "tiles", "tiled", "pottery",
        "glazed ceramic", "vitreous",
    ),
    # --- roughness / PBR -----------------------------------------------------------------------------------------
    "roughness_matte": (
        "matte", "matt", "mat finish", "matte finish", "matt finish", "flat finish", "non glossy", "non shiny",
        "non reflective", "nonreflective", "unpolished", "dull", "dull finish", "rough", "rough textured",
        "rough surface", "rough finish", "low sheen", "low gloss", "lustreless", "lusterless", "chalky",
        "satin free", "non gloss", "non lustrous", "unglazed", "flat sheen", "no sheen finish",
    ),
    "roughness_glossy": (
        "glossy", "gloss", "glossed", "high gloss", "shiny", "shining", "shine", "sheen", "reflective",
        "reflective sheen", "lustrous", "lustre", "luster", "polished", "highly polished", "lacquered", "lacquer",
        "varnished", "gleaming", "glassy", "glossy finish", "shiny finish", "gloss finish", "mirror finish",
        "mirror like", "glistening", "glazed", "enamelled", "enameled", "sleek and shiny", "high shine",
    ),
    "metallic": (
        "metallic", "metallic finish", "metallic sheen", "metallic look", "metallic looking", "metal look",
        "metal looking", "metal finish", "metal effect", "metallic effect", "metallic lustre", "metallic luster",
        "metallic shine", "chrome", "chromed", "chrome plated", "chrome finish", "metallic coating",
        "metallic surface", "metallic paint", "metallic sheen finish",
    ),
    # --- articulation --------------------------------------------------------------------------------------------
    "articulatable": (
        "articulated", "articulating", "articulatable", "articulable", "movable parts", "moveable parts",
        "moving parts", "parts that move", "parts that can move", "parts that can be moved", "movable part",
        "moving part", "that opens", "that open", "which opens", "which open", "that can open",
        "that can be opened", "can be opened", "can open", "opens", "openable", "hinged", "with hinges", "hinge",
        "hinges", "foldable", "folding", "fold out", "folds", "collapsible", "adjustable", "reclining",
        "swivel", "swiveling", "swivelling", "extendable", "extendible", "extending", "expandable",
        "retractable", "sliding", "pull out", "convertible", "with doors", "with a door", "with drawers",
        "with a drawer", "with a lid", "that can be adjusted", "can be adjusted", "that folds", "mechanical parts",
        "working parts", "operable", "that moves", "with parts that move", "that can be folded",
    ),
}

# ---------------------------------------------------------------------------------------------------------------
# function words
# ---------------------------------------------------------------------------------------------------------------
#: hedges that usually precede what they govern ("preferably wooden") and also work after it ("wooden, ideally").
HEDGES_BOTH: Final[dict[str, float]] = {
    "preferably": 0.8, "ideally": 0.8, "ideally also": 0.8, "i would prefer": 0.8, "would prefer": 0.8,
    "prefer": 0.8, "i prefer": 0.8, "i d prefer": 0.8, "if possible": 0.5, "if at all possible": 0.5,
    "where possible": 0.5, "maybe": 0.4, "perhaps": 0.4, "possibly": 0.4, "optionally": 0.4, "somewhat": 0.4,
    "slightly": 0.4, "a bit": 0.4, "a little bit": 0.4, "kinda": 0.4, "not necessarily": 0.3,
    "hopefully": 0.5, "ideally but not necessarily": 0.5,
}
#: hedges that follow what they govern ("wooden if you can", "metal would be nice").
HEDGES_POST: Final[dict[str, float]] = {
    "preferred": 0.8, "is preferred": 0.8, "ideal": 0.8, "would be ideal": 0.8, "if you can": 0.5,
    "if available": 0.5, "if there is one": 0.5, "if any": 0.5, "would be nice": 0.5, "would be good": 0.5,
    "would be great": 0.5, "is a plus": 0.5, "a plus": 0.5, "is a bonus": 0.5, "a bonus": 0.5, "nice to have": 0.5,
    "optional": 0.4, "not required": 0.4, "not essential": 0.4, "not a must": 0.4, "if it exists": 0.5,
    "ish": 0.4, "or so": 0.5,
}
#: words that hedge only when a property follows directly ("a little glossy", "kind of shiny"); otherwise the
#: fallback applies ("a little table" is small; "a kind of chair" is a chair).
HEDGES_BEFORE_PROPERTY: Final[dict[str, tuple[float, str | None]]] = {
    "a little": (0.4, "size_small"),
    "kind of": (0.4, None),
    "sort of": (0.4, None),
}

#: negations that precede what they govern.
NEGATIONS_PRE: Final[tuple[str, ...]] = (
    "not", "no", "non", "without", "anything but", "anything except", "anything other than", "everything but",
    "other than", "except", "except for", "excluding", "rather than", "instead of", "never", "nothing",
    "neither", "avoid", "avoiding", "lacking", "free of", "free from", "not any", "none of",
    "anything that is not", "but not",
)
#: negations that follow what they govern, adjacent only ("metal-free").
NEGATIONS_POST: Final[tuple[str, ...]] = ("free",)
#: negations after which concrete nouns are parts, not the target ("a cabinet without doors").
NEGATIONS_WITH_SCOPE: Final[frozenset[str]] = frozenset({"without", "lacking"})

#: spatial prepositions: what follows describes a location and adds nothing ("the lamp on the table").
LOCATION_PREPS: Final[tuple[str, ...]] = (
    "on", "onto", "upon", "next to", "beside", "besides", "near", "nearby", "by", "under", "underneath", "beneath",
    "below", "above", "over", "behind", "in front of", "inside", "within", "against", "between", "close to",
    "opposite", "opposite to", "across from", "facing", "left of", "right of", "to the left of",
    "to the right of", "on top of", "at", "around", "along", "alongside", "adjacent to", "among", "amongst",
    "outside", "outside of", "in", "into", "near to", "next", "in the middle of", "in the corner of",
    "at the end of", "in the corner", "located", "placed", "sitting on", "standing in", "standing on",
    "hanging on", "hanging from", "mounted on", "leaning against", "kept in", "found in", "stored in",
    "than",  # a comparison's other object is an anchor ("a lamp taller than the bookcase")
)
#: spatial prepositions that introduce a property instead when one follows ("in leather", "in a matte finish").
PROPERTY_PREPS: Final[frozenset[str]] = frozenset({"in"})

#: "with"-like words: concrete nouns after them are parts or companions, not the target.
WITH_WORDS: Final[tuple[str, ...]] = ("with", "featuring", "having", "has", "have", "that has", "which has", "including")
#: "for"-like words (after an attribute): what follows is a purpose ("a shelf for plants").
FOR_WORDS: Final[tuple[str, ...]] = (
    "for", "to hold", "to store", "to display", "used for", "meant for", "designed for", "to put", "to place",
    "to set", "to keep", "to rest",
)

#: clause boundaries (end every scope, stop every marker).
BOUNDARIES: Final[tuple[str, ...]] = (
    ";", ".", "!", "?", ":", "(", ")", "but", "although", "though", "however", "whereas", "while", "also",
)
#: relative pronouns: end location/with/for scopes.
RELATIVES: Final[tuple[str, ...]] = ("that", "which", "who", "whose", "where", "made", "crafted", "built", "constructed")
#: coordinators: bridge a negation or hedge over several properties ("not metal or leather").
COORDINATORS: Final[tuple[str, ...]] = ("and", "or", "nor", "as well as", "and also", "and or", "plus")

#: determiners and other empty words (skipped freely when a marker looks for its target).
FILLERS: Final[frozenset[str]] = frozenset({
    "a", "an", "the", "some", "any", "one", "ones", "this", "these", "those", "its", "it", "each", "either",
    "something", "thing", "things", "item", "items", "object", "objects", "piece", "pieces", "of", "is", "are",
    "be", "being", "been", "too", "very", "really", "quite", "rather", "fairly", "pretty", "relatively",
    "reasonably", "extremely", "super", "so", "type", "kind", "sort", "style", "looking", "finish", "finished",
    "surface", "look", "material", "materials", "from", "out", "entirely", "fully", "completely", "mostly",
    "partly", "made", "all", "must", "should", "needs", "need", "to", "please", "me", "find", "locate", "show",
    "get", "bring", "fetch", "where", "i", "you", "can", "could", "would", "want", "like", "am", "m", "we",
})

#: phrases that consume their words and add nothing (keep them from being read as markers or attributes).
NULL_PHRASES: Final[tuple[str, ...]] = (
    "looking for", "look for", "searching for", "search for", "hunting for", "i m looking for", "i am looking for",
    "as long as", "at least", "at most", "no matter", "nothing but", "in general", "in particular", "of course",
    "table mat", "place mat", "placemat", "table cloth", "tablecloth", "table runner", "bath towel", "lamp shade",
    "lampshade", "bed sheet", "bed linen", "bed cover", "bedspread", "chair cushion", "sofa cushion",
    "couch cushion", "seat cushion", "curtain rod", "curtain rail", "shower curtain rail", "light switch",
    "light bulb", "lightbulb", "plant food", "mirror image", "bath towel", "ask for", "go for", "in stock",
    "high backed", "low backed", "shower head", "in a way", "free standing", "freestanding",
)

#: nouns that, right after a category noun, make that noun a modifier ("chair cushion", "sofa pillow").
COMPOUND_HEADS: Final[frozenset[str]] = frozenset({
    "cushion", "cushions", "pillow", "pillows", "cover", "covers", "cloth", "shade", "shades", "rod", "rods",
    "rail", "rails", "leg", "legs", "sheet", "sheets", "skirt", "bracket", "brackets", "knob", "knobs", "handle",
    "handles", "bulb", "bulbs", "switch", "hook", "hooks", "pad", "pads", "hardware", "fabric", "fabrics",
    "tieback", "tiebacks", "ring", "rings", "stand", "stands", "pot", "pots", "liner", "protector", "slipcover",
    "pattern", "patterned", "patterns", "motif", "motifs", "design", "vase", "vases", "print", "prints",
})

#: room and location nouns (they add nothing; after "in" they make the phrase a location).
ROOM_WORDS: Final[frozenset[str]] = frozenset({
    "room", "rooms", "kitchen", "bathroom", "bedroom", "living", "lounge", "dining", "hallway", "hall", "corridor",
    "office", "study", "den", "nursery", "garage", "laundry", "basement", "attic", "foyer", "entryway", "entrance",
    "porch", "balcony", "patio", "terrace", "garden", "closet", "pantry", "washroom", "toilet room", "loft",
    "playroom", "library", "house", "home", "apartment", "flat", "space", "area", "corner", "floor", "ceiling",
    "wall", "walls", "window", "windows", "door", "doorway", "stairs", "staircase", "upstairs", "downstairs",
})

#: words after which a "?noun" is still a noun (function words).
NOUN_FOLLOWERS: Final[frozenset[str]] = frozenset({
    "that", "which", "who", "with", "made", "in", "on", "at", "by", "for", "near", "next", "beside", "from", "of",
    "please", "and", "or", "is", "are", "crafted", "built", "without", "not", "there", "here", "if", "ideally",
    "preferably", "maybe", "perhaps", "would", "somewhere", "under", "above", "behind", "against", "to", "covered",
    "upholstered", "finished", "having", "featuring", "but", "except", "rather", "instead", "free", "over",
})

#: material words that have no attribute in the vocabulary (reported in the note, never weighted).
OOV_MATERIAL_WORDS: Final[frozenset[str]] = frozenset({
    "marble", "stone", "granite", "concrete", "plastic", "acrylic", "glass", "rattan", "wicker", "resin", "paper",
    "cardboard", "quartz", "slate", "rubber", "vinyl", "jute", "sisal", "cane", "mesh", "foam", "silk", "satin",
    "velcro", "lucite", "perspex", "plexiglass", "terrazzo", "onyx", "travertine", "laminate", "melamine",
})

# ---------------------------------------------------------------------------------------------------------------
# motion, leading locatives, function phrases, out-of-vocabulary nouns (see docs/queries.md, "Sentence rules")
# ---------------------------------------------------------------------------------------------------------------
#: verbs of motion (all forms): after one, "over/up/back/across ... to X" names the goal X, the target.
MOTION_VERBS: Final[frozenset[str]] = frozenset({
    "go", "goes", "going", "went", "gone", "come", "comes", "coming", "came", "walk", "walks", "walking", "walked",
    "head", "heads", "heading", "headed", "move", "moves", "moving", "moved", "get", "gets", "getting", "got",
    "run", "runs", "running", "ran", "step", "steps", "stepping", "stepped", "wander", "wanders", "wandering",
    "wandered", "stroll", "strolls", "strolling", "strolled", "drive", "drives", "driving", "drove", "roll",
    "rolls", "rolling", "rolled", "navigate", "navigates", "navigating", "navigated", "proceed", "proceeds",
    "proceeding", "proceeded", "travel", "travels", "travelling", "traveling", "travelled", "traveled", "turn",
    "turns", "turning", "turned", "hurry", "hurries", "hurrying", "hurried", "return", "returns", "returning",
    "returned", "way",  # "make your way over to"
    # verbs that also take an object ("take me to the chair"; "bring the lamp to the table": a destination)
    "take", "takes", "taking", "took", "taken", "bring", "brings", "bringing", "brought", "carry", "carries",
    "carrying", "carried", "push", "pushes", "pushing", "pushed", "pull", "pulls", "pulling", "pulled", "drag",
    "drags", "dragging", "dragged", "lead", "leads", "leading", "guide", "guides", "guiding", "guided",
})
#: particles of a motion verb: "walk *over* to", "head *back* to", "come *on over* to", "go *across* to".
MOTION_PARTICLES: Final[frozenset[str]] = frozenset({
    "over", "up", "down", "back", "across", "around", "round", "along", "on", "by", "in", "off", "right", "straight",
    "then", "just", "now", "please",
})
#: words that end a motion phrase at its goal ("to", "towards").
GOAL_WORDS: Final[frozenset[str]] = frozenset({"to", "towards", "toward", "until", "till"})
#: words that start the next step of an instruction ("walk to the bed *and* find the lamp", "..., *then* get ...").
THEN_WORDS: Final[frozenset[str]] = frozenset({"and", "then", "and then", "and also", "plus"})
#: empty words between a step word and its verb ("and *then* find", "and *please* get", "and *you can* see").
SEARCH_FILLERS: Final[frozenset[str]] = frozenset({"please", "you", "i", "we", "can", "could", "will", "should", "try", "to"})
#: verbs that name what is looked for: after a motion goal they make the goal a waypoint.
SEARCH_VERBS: Final[frozenset[str]] = frozenset({
    "find", "locate", "get", "grab", "fetch", "pick", "look for", "search for", "looking for", "searching for", "spot",
    "see", "show", "bring", "take", "check", "open", "use", "identify",
})
#: path prepositions: after a motion verb they name what is passed on the way ("walk past the bed to the chair").
PATH_PREPS: Final[frozenset[str]] = frozenset({
    "past", "through", "via", "beyond", "across", "around", "round", "along", "over", "by", "under", "between",
})
#: after a particle, these also end the motion phrase ("come over and find the lamp", "walk over there").
PARTICLE_ENDS: Final[frozenset[str]] = frozenset({"and", "there", "here", ",", ".", ";", "!", "?"})

#: copulas: a location phrase ends at one ("the chair next to the table *is* wooden").
COPULAS: Final[frozenset[str]] = frozenset({"is", "are", "was", "were"})
#: words that end a *leading* location phrase, the one that opens its sentence before any attribute
#: ("in the corner *there* is a chair", "next to the bed *stands* a lamp", "by the window *you* will see ...").
LEADING_LOC_ENDS: Final[frozenset[str]] = frozenset({
    "there", "it", "stands", "stand", "sits", "sit", "hangs", "hang", "lies", "lie", "rests", "rest", "you", "we",
    "i", "find", "locate", "see", "look", "spot", "get", "show", "search", "grab", "fetch", "bring",
})
#: words that refer back to the target in a later sentence ("*it* is wooden", "*this* table is small").
REFERENCES: Final[frozenset[str]] = frozenset({"it", "its", "itself", "this", "these", "they", "them", "their"})
#: words that make a category a new object, not a reference to the target ("*a* chair is in front of it").
INDEFINITES: Final[frozenset[str]] = frozenset({"a", "an", "another", "other", "some", "one", "two", "three", "several"})

#: function phrases: what an object is for. They give its category only when the query names no category of its
#: own ("something wooden to sit on" -> seating; "a rug to sit on" stays a carpet).
_THINGS: Final[tuple[str, ...]] = (
    "things", "stuff", "items", "objects", "something", "my things", "my stuff", "books", "my books",
)
FUNCTION_PHRASES: Final[dict[str, tuple[str, ...]]] = {
    "super_seating_furniture": (
        "to sit on", "to sit in", "to sit upon", "to sit", "to sit down", "to sit down on", "to sit down in",
        "to perch on", "to take a seat", "to take a seat on", "to seat",
    ),
    "super_sleeping_furniture": (
        "to sleep on", "to sleep in", "to sleep upon", "to sleep", "to lie on", "to lie in", "to lie upon",
        "to lie down", "to lie down on", "to lie down in", "to lay on", "to lay down on", "to lay down",
        "to nap on", "to nap in", "to take a nap on",
    ),
    "super_support_furniture": (
        *(f"to {v} {t} {p}" for v in ("put", "place", "set", "rest", "lay") for t in _THINGS for p in ("on", "down on", "upon")),
        "to work at", "to write at", "to eat at", "to write on", "to work on",
    ),
    "super_storage_furniture": (
        *(
            f"to {v} {t}{p}" for v in ("store", "keep", "put", "stash", "stow", "hold")
            for t in _THINGS for p in (" in", " away in", " away", "")
            if p or v != "put"  # "to put things" alone says nothing about storage
        ),
        "to store my clothes in", "to keep my clothes in", "to hang clothes in",
    ),
    "super_lighting": ("to read by", "to see by", "to light the room", "to light up the room", "to light the space"),
    "super_mirror": ("to see myself in", "to look at myself in", "to check my reflection in", "to check myself in"),
    "super_curtain": ("to cover the window", "to cover the windows", "to block the light", "to block out the light",
                      "to block out light", "to keep the light out"),
    "super_floor_covering": ("to cover the floor", "to walk on barefoot"),
    "super_bathroom_fixtures": ("to wash my hands in", "to wash my hands", "to wash hands in", "to bathe in",
                                "to take a bath in", "to shower in", "to wash up in"),
}

#: object nouns outside the vocabulary: as the head of the target they are named in ``unknown`` and the note
#: (never weighted), so that "a ceramic vase" says that only "ceramic" can be ranked. ``"x|xs"`` gives the plural.
OOV_NOUNS: Final[tuple[str, ...]] = (
    "vase", "refrigerator", "fridge", "freezer", "tv", "television", "telly", "monitor", "computer", "laptop",
    "keyboard", "printer", "phone", "telephone", "clock", "alarm clock", "book", "pillow", "cushion", "blanket",
    "duvet", "quilt", "towel", "basket", "laundry basket", "hamper", "box|boxes", "bin", "trash can", "garbage can",
    "wastebasket", "waste basket", "bucket", "bottle", "cup", "mug", "bowl", "plate", "jar", "candle",
    "candlestick", "candle holder", "microwave", "oven", "stove", "cooker", "dishwasher", "washing machine",
    "washer", "dryer", "tumble dryer", "radiator", "heater", "fan", "ceiling fan", "air conditioner", "speaker",
    "radio", "stereo", "piano", "guitar", "toy", "doll", "teddy bear", "backpack", "bag", "suitcase", "umbrella",
    "shoe", "coat", "hat", "hanger", "coat rack", "coat hanger", "rack", "fireplace", "bicycle", "bike",
    "treadmill", "ladder", "kettle", "toaster", "blender", "coffee maker", "coffee machine", "projector",
    "camera", "globe", "trophy", "aquarium", "fish tank", "cage", "crate", "mattress", "headboard", "nightstand",
    "night stand", "vanity", "tray", "tablet", "game console", "console", "dustbin", "recycling bin", "cookware",
    "pan", "saucepan", "frying pan",
)
