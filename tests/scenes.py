"""Small scenes as text, shared by the tests of the loader and of the command line."""

#: A closed unit box seen from inside (every face winds inward): five one-sided grey
#: walls (``white``, ``sides 1``) and a two-sided warm lamp for a ceiling (``lamp``,
#: ``sides 2``, ``ed 683`` lm/m^2: 1 W/m^2 of luminance).
BOX_MGF = """# a closed unit box, faces wind inward
m white =
\tsides 1
\tc
\t\tcxy 0.3333 0.3333
\trd 0.5
m lamp =
\tsides 2
\tc
\t\tcct 3000
\trd 0.2
\ted 683
v a =
\tp 0 0 0
v b =
\tp 1 0 0
v c =
\tp 1 1 0
v d =
\tp 0 1 0
v e =
\tp 0 0 1
v f =
\tp 1 0 1
v g =
\tp 1 1 1
v h =
\tp 0 1 1
m white
f a b c d
f a e f b
f b f g c
f c g h d
f d h e a
m lamp
f e h g f
"""
