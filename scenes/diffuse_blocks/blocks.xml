<?xml version="1.0" encoding="utf-8"?>
<!-- Made by scripts/make_scenes.py: the boxes of scenes/diffuse_blocks.xml. -->
<scene version="3.0.0">
    <shape type="ply" id="block_00">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.4597" y="1.1609" z="0.4123"/>
            <rotate y="1" angle="50.753"/>
            <translate x="-2.6669" y="-0.4196" z="-2.3121"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_01">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.5307" y="0.8704" z="0.3490"/>
            <rotate y="1" angle="81.665"/>
            <translate x="-2.5746" y="-0.5648" z="-1.4055"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_02">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.6554" y="1.4380" z="0.3102"/>
            <rotate y="1" angle="56.267"/>
            <translate x="-2.4048" y="-0.2810" z="-0.4310"/>
        </transform>
        <ref id="clay"/>
    </shape>
    <shape type="ply" id="block_03">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.3505" y="1.0514" z="0.6148"/>
            <rotate y="1" angle="11.757"/>
            <translate x="-2.6970" y="-0.4743" z="0.6684"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_04">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.4503" y="0.9608" z="0.5433"/>
            <rotate y="1" angle="79.228"/>
            <translate x="-2.4802" y="-0.5196" z="1.4551"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_05">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.6494" y="0.6959" z="0.5503"/>
            <rotate y="1" angle="15.381"/>
            <translate x="-2.3601" y="-0.6521" z="2.3479"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_06">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.5913" y="0.4508" z="0.3068"/>
            <rotate y="1" angle="63.239"/>
            <translate x="-1.6237" y="-0.7746" z="-2.5421"/>
        </transform>
        <ref id="clay"/>
    </shape>
    <shape type="ply" id="block_07">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.3857" y="0.5694" z="0.3208"/>
            <rotate y="1" angle="67.670"/>
            <translate x="-1.6910" y="-0.7153" z="-1.6461"/>
        </transform>
        <ref id="moss"/>
    </shape>
    <shape type="ply" id="block_08">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.4361" y="0.7177" z="0.4381"/>
            <rotate y="1" angle="84.696"/>
            <translate x="-1.6037" y="-0.6411" z="-0.3234"/>
        </transform>
        <ref id="clay"/>
    </shape>
    <shape type="ply" id="block_09">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.5880" y="1.0819" z="0.5297"/>
            <rotate y="1" angle="47.911"/>
            <translate x="-1.5362" y="-0.4591" z="0.5788"/>
        </transform>
        <ref id="moss"/>
    </shape>
    <shape type="ply" id="block_10">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.6011" y="1.1808" z="0.5473"/>
            <rotate y="1" angle="67.823"/>
            <translate x="-1.5051" y="-0.4096" z="1.5904"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_11">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.3622" y="0.6028" z="0.5688"/>
            <rotate y="1" angle="59.692"/>
            <translate x="-1.4259" y="-0.6986" z="2.5368"/>
        </transform>
        <ref id="moss"/>
    </shape>
    <shape type="ply" id="block_12">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.6692" y="0.3861" z="0.5042"/>
            <rotate y="1" angle="61.193"/>
            <translate x="-0.5672" y="-0.8069" z="-2.6921"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_13">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.3157" y="0.6125" z="0.3331"/>
            <rotate y="1" angle="58.369"/>
            <translate x="-0.4077" y="-0.6937" z="-1.6979"/>
        </transform>
        <ref id="clay"/>
    </shape>
    <shape type="ply" id="block_14">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.4344" y="1.4783" z="0.5309"/>
            <rotate y="1" angle="20.103"/>
            <translate x="-0.4328" y="-0.2609" z="-0.3562"/>
        </transform>
        <ref id="clay"/>
    </shape>
    <shape type="ply" id="block_15">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.6216" y="1.4982" z="0.5002"/>
            <rotate y="1" angle="11.656"/>
            <translate x="-0.5715" y="-0.2509" z="0.6947"/>
        </transform>
        <ref id="clay"/>
    </shape>
    <shape type="ply" id="block_16">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.3408" y="1.2076" z="0.5610"/>
            <rotate y="1" angle="46.505"/>
            <translate x="-0.5500" y="-0.3962" z="1.4348"/>
        </transform>
        <ref id="moss"/>
    </shape>
    <shape type="ply" id="block_17">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.4176" y="0.9469" z="0.3357"/>
            <rotate y="1" angle="18.304"/>
            <translate x="-0.4401" y="-0.5266" z="2.4617"/>
        </transform>
        <ref id="moss"/>
    </shape>
    <shape type="ply" id="block_18">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.6343" y="0.3483" z="0.6924"/>
            <rotate y="1" angle="71.189"/>
            <translate x="0.5096" y="-0.8258" z="-2.3597"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_19">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.6167" y="0.6261" z="0.3582"/>
            <rotate y="1" angle="7.138"/>
            <translate x="0.3224" y="-0.6870" z="-1.6835"/>
        </transform>
        <ref id="moss"/>
    </shape>
    <shape type="ply" id="block_20">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.4638" y="1.4873" z="0.5595"/>
            <rotate y="1" angle="88.672"/>
            <translate x="0.3916" y="-0.2564" z="-0.4879"/>
        </transform>
        <ref id="moss"/>
    </shape>
    <shape type="ply" id="block_21">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.4292" y="0.4372" z="0.3612"/>
            <rotate y="1" angle="81.747"/>
            <translate x="0.3967" y="-0.7814" z="0.3703"/>
        </transform>
        <ref id="clay"/>
    </shape>
    <shape type="ply" id="block_22">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.5657" y="0.9029" z="0.4805"/>
            <rotate y="1" angle="40.189"/>
            <translate x="0.5319" y="-0.5485" z="1.3178"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_23">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.6980" y="0.3145" z="0.4154"/>
            <rotate y="1" angle="48.109"/>
            <translate x="0.4830" y="-0.8427" z="2.4301"/>
        </transform>
        <ref id="clay"/>
    </shape>
    <shape type="ply" id="block_24">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.3123" y="1.4356" z="0.4058"/>
            <rotate y="1" angle="78.733"/>
            <translate x="1.5027" y="-0.2822" z="-2.4302"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_25">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.3982" y="0.6781" z="0.4066"/>
            <rotate y="1" angle="87.802"/>
            <translate x="1.5112" y="-0.6610" z="-1.3442"/>
        </transform>
        <ref id="moss"/>
    </shape>
    <shape type="ply" id="block_26">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.6011" y="0.4843" z="0.6405"/>
            <rotate y="1" angle="16.550"/>
            <translate x="1.3421" y="-0.7578" z="-0.5174"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_27">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.4376" y="0.3740" z="0.5046"/>
            <rotate y="1" angle="45.590"/>
            <translate x="1.3652" y="-0.8130" z="0.6210"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_28">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.4689" y="0.4979" z="0.6973"/>
            <rotate y="1" angle="52.671"/>
            <translate x="1.4192" y="-0.7511" z="1.5402"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_29">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.3827" y="0.7289" z="0.6881"/>
            <rotate y="1" angle="48.719"/>
            <translate x="1.6934" y="-0.6356" z="2.6535"/>
        </transform>
        <ref id="moss"/>
    </shape>
    <shape type="ply" id="block_30">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.3354" y="1.4215" z="0.6857"/>
            <rotate y="1" angle="52.987"/>
            <translate x="2.5884" y="-0.2892" z="-2.4712"/>
        </transform>
        <ref id="moss"/>
    </shape>
    <shape type="ply" id="block_31">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.5845" y="1.3167" z="0.3835"/>
            <rotate y="1" angle="57.021"/>
            <translate x="2.4270" y="-0.3417" z="-1.6026"/>
        </transform>
        <ref id="moss"/>
    </shape>
    <shape type="ply" id="block_32">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.5276" y="0.4328" z="0.3199"/>
            <rotate y="1" angle="66.468"/>
            <translate x="2.4288" y="-0.7836" z="-0.3617"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_33">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.3919" y="1.3773" z="0.5738"/>
            <rotate y="1" angle="43.884"/>
            <translate x="2.5686" y="-0.3114" z="0.6891"/>
        </transform>
        <ref id="stone"/>
    </shape>
    <shape type="ply" id="block_34">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.3261" y="1.0705" z="0.3402"/>
            <rotate y="1" angle="14.218"/>
            <translate x="2.3601" y="-0.4648" z="1.6173"/>
        </transform>
        <ref id="clay"/>
    </shape>
    <shape type="ply" id="block_35">
        <string name="filename" value="meshes/box.ply"/>
        <transform name="to_world">
            <scale x="0.6031" y="1.4168" z="0.4518"/>
            <rotate y="1" angle="23.489"/>
            <translate x="2.4309" y="-0.2916" z="2.6924"/>
        </transform>
        <ref id="moss"/>
    </shape>
</scene>
