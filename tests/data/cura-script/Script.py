# A stand-in for Cura's PostProcessingPlugin Script base class, for running a Cura
# post-processing script outside Cura (tests): settings are their defaults unless set.
import json


class Script:
    def __init__(self):
        self.values = {}

    def getSettingValueByKey(self, key):
        if key in self.values:
            return self.values[key]
        return json.loads(self.getSettingDataString())["settings"][key]["default_value"]
