"""The brightest stars: 108 stars (V <= 4.3, all 57 navigational stars among them) with their
J2000.0 positions, visual magnitudes and spectral classes.

Source: the Hipparcos Catalogue (ESA 1997, SP-1200; CDS I/239, hip_main.dat), as tabulated by
PyEphem 4.2.1's ``ephem/stars.py`` (MIT licence; Brandon Rhodes), which carries the 1991.25
Hipparcos positions to epoch J2000.0 with their proper motions (Skyfield) and names them after
the IAU Catalog of Star Names. Copied here unchanged except that aliases of one star (e.g.
Adara/Adhara) are kept once, and the proper motions are dropped (the largest here, Arcturus's 2.3"/yr,
moves it 0.02 degrees in 30 years). The magnitudes are Hipparcos' V (Johnson) magnitudes.

Columns: name, right ascension (hours, J2000.0), declination (degrees, J2000.0), V magnitude,
spectral class (Morgan-Keenan letter and subclass).
"""

TABLE = """\
Acamar,2.971021,-40.30467,2.88,A4
Achernar,1.628568,-57.23676,0.45,B3
Acrux,12.443304,-63.09909,0.77,B0
Adara,6.977097,-28.97208,1.50,B2
Agena,14.063723,-60.37304,0.61,B1
Albereo,19.512022,27.95968,3.05,K3
Alcaid,13.792344,49.31327,1.85,B3
Alcor,13.420427,54.98796,3.99,A5
Alcyone,3.791410,24.10514,2.85,B7
Aldebaran,4.598677,16.50930,0.87,K5
Alderamin,21.309659,62.58557,2.45,A7
Alfirk,21.477666,70.56072,3.23,B2
Algenib,0.220598,15.18360,2.83,B2
Algieba,10.332876,19.84149,2.01,K0
Algol,3.136148,40.95565,2.09,B8
Alhena,6.628528,16.39925,1.93,A0
Alioth,12.900486,55.95982,1.76,A0
Almach,2.064987,42.32972,2.10,B8
Alnair,22.137218,-46.96098,1.73,B7
Alnilam,5.603559,-1.20192,1.69,B0
Alnitak,5.679313,-1.94257,1.74,O9
Alphard,9.459790,-8.65860,1.99,K3
Alphecca,15.578130,26.71469,2.22,A0
Alpheratz,0.139794,29.09043,2.07,B9
Alshain,19.921887,6.40676,3.71,G8
Altair,19.846389,8.86832,0.76,A7
Ankaa,0.438070,-42.30598,2.40,K0
Antares,16.490128,-26.43200,1.06,M1
Arcturus,14.261020,19.18241,-0.05,K2
Arkab Posterior,19.386982,-44.79978,4.27,F2
Arkab Prior,19.377303,-44.45896,3.96,B9
Arneb,5.545504,-17.82229,2.58,F0
Atlas,3.819373,24.05342,3.62,B8
Atria,16.811082,-69.02772,1.91,K2
Avior,8.375232,-59.50948,1.86,K3
Bellatrix,5.418851,6.34970,1.64,B2
Betelgeuse,5.919529,7.40706,0.45,M2
Canopus,6.399197,-52.69566,-0.62,F0
Capella,5.278155,45.99799,0.08,M1
Caph,0.152968,59.14978,2.28,F2
Castor,7.576629,31.88828,1.58,A2
Cebalrai,17.724543,4.56730,2.76,K2
Deneb,20.690532,45.28034,1.25,A2
Denebola,11.817660,14.57206,2.14,A3
Diphda,0.726492,-17.98660,2.04,K0
Dubhe,11.062130,61.75103,1.81,F7
Electra,3.747927,24.11334,3.72,B6
Elnath,5.438198,28.60745,1.65,B7
Eltanin,17.943436,51.48889,2.24,K5
Enif,21.736433,9.87501,2.38,K2
Fomalhaut,22.960846,-29.62224,1.17,A3
Gacrux,12.519433,-57.11321,1.59,M4
Gienah Corvi,12.263436,-17.54193,2.58,B8
Hamal,2.119558,23.46242,2.01,K2
Izar,14.749783,27.07422,2.35,A0
Kaus Australis,18.402866,-34.38462,1.79,B9
Kochab,14.845091,74.15550,2.07,K4
Maia,3.763780,24.36775,3.87,B8
Markab,23.079348,15.20526,2.49,B9
Megrez,12.257100,57.03262,3.32,A3
Menkalinan,5.992145,44.94743,1.90,A2
Menkar,3.037992,4.08973,2.54,M2
Menkent,14.111375,-36.36995,2.06,K0
Merak,11.030688,56.38243,2.34,A1
Merope,3.772104,23.94836,4.14,B6
Miaplacidus,9.219993,-69.71721,1.67,A2
Mimosa,12.795351,-59.68876,1.25,B0
Minkar,12.168745,-22.61977,3.02,K2
Mintaka,5.533445,-0.29909,2.25,O9
Mirach,1.162201,35.62056,2.07,M0
Mirfak,3.405381,49.86118,1.79,F5
Mirzam,6.378329,-17.95592,1.98,B1
Mizar,13.398762,54.92536,2.23,A2
Naos,8.059735,-40.00315,2.21,O5
Nihal,5.470756,-20.75944,2.81,G5
Nunki,18.921090,-26.29672,2.05,B2
Peacock,20.427461,-56.73509,1.94,B2
Phecda,11.897180,53.69476,2.41,A0
Polaris,2.530301,89.26411,1.97,F7
Pollux,7.755264,28.02620,1.16,K0
Procyon,7.655033,5.22499,0.40,F5
Rasalgethi,17.244127,14.39033,2.78,M5
Rasalhague,17.582242,12.56003,2.08,A5
Regulus,10.139531,11.96721,1.36,B7
Rigel,5.242298,-8.20164,0.18,B8
Rigil Kentaurus,14.660138,-60.83398,-0.01,G2
Rukbat,19.398105,-40.61594,3.96,B8
Sabik,17.172969,-15.72491,2.43,A2
Sadalmelik,22.096399,-0.31985,2.95,G2
Sadr,20.370473,40.25668,2.23,F8
Saiph,5.795941,-9.66960,2.07,B0
Scheat,23.062905,28.08279,2.44,M2
Schedar,0.675122,56.53733,2.24,K0
Shaula,17.560144,-37.10382,1.62,B1
Sheliak,18.834665,33.36267,3.52,A8
Sirius,6.752477,-16.71612,-1.44,A0
Spica,13.419883,-11.16132,0.98,B1
Suhail,9.133266,-43.43259,2.23,K4
Sulafat,18.982395,32.68956,3.25,B9
Tarazed,19.770994,10.61326,2.72,K3
Taygeta,3.753471,24.46728,4.30,B6
Thuban,14.073153,64.37585,3.67,A0
Unukalhai,15.737799,6.42563,2.63,K2
Vega,18.615649,38.78369,0.03,A0
Vindemiatrix,13.036277,10.95915,2.85,G8
Wezen,7.139857,-26.39320,1.83,F8
Zaurak,3.967157,-13.50852,2.97,M1
Zubenelgenubi,14.847976,-16.04178,2.75,A3
"""


def rows() -> list[tuple[str, float, float, float, str]]:
    """(name, ra_hours, dec_deg, v_mag, spectral_class) of every star of the table."""
    out = []
    for line in TABLE.splitlines():
        name, ra, dec, mag, sp = line.split(",")
        out.append((name, float(ra), float(dec), float(mag), sp))
    return out
