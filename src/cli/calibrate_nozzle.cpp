// `fusedep calibrate plate | render | fit`: the nozzle's test plate, the scan a nozzle would give
// of it, and the nozzle's volumes fitted from a real scan (src/calib/, docs/calibrate-nozzle.md).
#include <fmt/format.h>

#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>

#include "calib/nozzle_plate.h"
#include "calib/plate_render.h"
#include "calib/scan_fit.h"
#include "cli/common.h"
#include "cli/printers.h"
#include "cli/progress.h"
#include "util/error.h"
#include "util/files.h"
#include "util/json.h"

namespace fusedep::cli {

namespace {

namespace fs = std::filesystem;

struct PlateArgs {
  std::string printer, materials, pairs, nozzle, flavor, output, marlin_mixing;
  double bead_width = 0, layer_height = 0, lag_volume = 0, row_length = 120;
  double preview_dpi = 50;
};

struct RenderArgs {
  std::string layout, nozzle, materials, output;
  double dpi = 150;
};

struct FitArgs {
  std::string scan, layout, materials, output, report;
};

// The plate folder's copy of the materials the plate was made for, named by its layout.
constexpr const char* kPlateMaterials = "materials.json";

// The materials named on the command line, else the layout's own file (which must lie in the
// layout's folder: a layout is a file, and fusedep reads no file a file names outside its
// folder), else the default.
Materials PlateMaterials(const std::string& option, const PlateLayout& layout,
                         const std::string& layout_path) {
  if (!option.empty()) return LoadMaterials(option);
  if (layout.materials_file.empty()) return LoadMaterials(DefaultMaterialsPath());
  fs::path file;
  try {
    file = ResolveNamedFile(layout_path, layout.materials_file, "materials_file");
  } catch (const Error& e) {
    throw Error(fmt::format("{}; pass --materials FILE to name the materials", e.what()));
  }
  return LoadMaterials(file);
}

void RunPlate(const PlateArgs& a) {
  PrinterDescription printer = run::LoadPrinterOption(a.printer);
  run::ApplyMarlinMixing(printer, a.marlin_mixing);
  const fs::path materials_path = run::MaterialsPathFor(a.materials, printer);
  const std::string materials_text = ReadFile(materials_path, kMaxJsonFileBytes);
  const Materials materials = ParseMaterials(materials_text, materials_path.string());
  CheckPrinterInputs(printer, materials.size(), materials.source);
  PlateOptions o;
  if (!a.pairs.empty()) o.pairs = ParsePairs(a.pairs, materials);
  o.bead_width = a.bead_width;
  o.layer_height = a.layer_height;
  o.lag_volume = a.lag_volume;
  o.row_length = a.row_length;
  o.guess = LoadVolumeNozzle(NozzlePathFor(a.nozzle, printer));
  PlateLayout layout = MakeNozzlePlate(printer, materials, o);
  layout.materials_file = kPlateMaterials;  // the copy written beside layout.json
  const GcodeFlavor flavor = a.flavor.empty() ? printer.flavor : ParseGcodeFlavor(a.flavor);
  const std::string gcode = WritePlateGcode(layout, printer, flavor);
  const Image preview = RenderPlateScan(layout, materials, o.guess, a.preview_dpi);
  const fs::path dir = a.output;
  CreateOutputFolder(dir);
  WriteFileAtomically(dir / "plate.gcode", gcode);
  WriteFileAtomically(dir / kPlateMaterials, materials_text);
  WriteFileAtomically(dir / "layout.json", DumpJson(PlateLayoutToJson(layout), 1) + "\n");
  SavePng(dir / "preview.png", preview);
  double bead = 0;
  for (const PlateStroke& s : layout.strokes) bead += s.Length();
  std::printf(
      "%s: test plate %.0f x %.0f mm, %zu lines, %zu markers, bead %.2f x %.2f mm, %.1f m "
      "of bead (%.1f cm^3); lags up to %.1f mm^3 resolved\n",
      (dir / "plate.gcode").string().c_str(), layout.x1 - layout.x0, layout.y1 - layout.y0,
      layout.lines.size(), layout.markers.size(), layout.bead_width, layout.layer_height,
      bead / 1000, bead * layout.BeadArea() / 1000, layout.lag_volume);
}

void RunRender(const RenderArgs& a) {
  const PlateLayout layout = LoadPlateLayout(a.layout);
  const Materials materials = PlateMaterials(a.materials, layout, a.layout);
  const VolumeNozzle nozzle = LoadVolumeNozzle(a.nozzle.empty() ? DefaultNozzlePath() : a.nozzle);
  const Image scan = RenderPlateScan(layout, materials, nozzle, a.dpi);
  SavePng(a.output, scan);
  std::printf("%s: %d x %d px at %.0f dpi (dead volume %.3g mm^3, mixing volume %.3g mm^3)\n",
              a.output.c_str(), scan.width, scan.height, a.dpi, nozzle.dead_volume,
              nozzle.mixing_volume);
}

void RunFit(const FitArgs& a) {
  const std::string bytes = ReadFile(a.scan, kMaxImageFileBytes);
  const Image scan = LoadImage(a.scan);
  const PlateLayout layout = LoadPlateLayout(a.layout);
  const Materials materials = PlateMaterials(a.materials, layout, a.layout);
  NozzleFit fit;
  {
    ProgressBar bar("fit", 4, "stages");
    fit.registration = RegisterScan(scan, layout);
    bar.Update(1, "registered");
    fit.profiles = SampleProfiles(scan, fit.registration, layout, materials);
    bar.Update(2, "sampled");
    fit.exponential = FitProfiles(fit.profiles, layout, "exponential");
    bar.Update(3, "eq. 2 fitted");
    fit.ramp = FitProfiles(fit.profiles, layout, "ramp");
    bar.Update(4, "ramp fitted");
  }
  JudgeNozzleFit(fit, layout);
  const nlohmann::json nozzle =
      FittedNozzleJson(fit, fs::path(a.scan).filename().string(), Fnv1a64(bytes), a.layout);
  VolumeNozzleFromJson(nozzle, a.output);  // what is written must load
  WriteFileAtomically(a.output, DumpJson(nozzle, 2) + "\n");
  if (!a.report.empty()) {
    const fs::path dir = a.report;
    CreateOutputFolder(dir);
    WriteFileAtomically(dir / "fit.svg", FitReportSvg(fit, layout));
    WriteFileAtomically(dir / "fit.json", DumpJson(FitFiguresJson(fit), 2) + "\n");
    SavePng(dir / "registration.png", RegistrationImage(scan, fit, layout));
  }
  const ModelFit& e = fit.exponential;
  std::printf(
      "%s: dead volume %.3f +- %.3f mm^3, mixing volume %.3f +- %.3f mm^3 (RMS %.4f over %d "
      "samples, %zu markers%s); delay + ramp: %.3f, %.3f mm^3 (RMS %.4f); %s fits better\n",
      a.output.c_str(), e.delay.value, e.delay.sigma, e.width.value, e.width.sigma, e.rms,
      e.samples, fit.registration.ids.size(), fit.registration.mirrored ? ", mirrored" : "",
      fit.ramp.delay.value, fit.ramp.width.value, fit.ramp.rms, fit.better.c_str());
  for (const std::string& w : fit.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
}

}  // namespace

void RegisterCalibrateNozzle(CLI::App& calibrate) {
  auto plate = std::make_shared<PlateArgs>();
  CLI::App* p = calibrate.add_subcommand(
      "plate", "Write the nozzle test plate: G-code, layout.json and a preview of the scan");
  p->add_option("--printer", plate->printer, PrinterOptionHelp("bed, bead, start and end code"));
  p->add_option("--materials", plate->materials,
                "Materials file; default: the printer's, else " + DefaultMaterialsPath().string());
  p->add_option("--pairs", plate->pairs,
                "Material pairs of the test lines, A:B,C:D (default: consecutive materials)");
  p->add_option("--bead-width", plate->bead_width,
                "Bead width, mm (default: twice the printer's line width)")
      ->check(PositiveNumber(kMaxPlateBeadWidth, "mm"));
  p->add_option("--layer-height", plate->layer_height,
                "Bead height, mm (default: 1.5 times the printer's layer height)")
      ->check(PositiveNumber(kMaxPlateLayerHeight, "mm"));
  p->add_option("--lag-volume", plate->lag_volume,
                "Largest dead + 6 mixing volume the plate resolves, mm^3 (default: 1.25 times "
                "that of --nozzle)")
      ->check(PositiveNumber(kMaxNozzleVolume, "mm^3"));
  p->add_option(
      "--nozzle", plate->nozzle,
      "Nozzle file the plate is sized for and previewed with; default: the printer's, else " +
          DefaultNozzlePath());
  p->add_option("--row-length", plate->row_length, "Length of a test line's rows, mm")
      ->capture_default_str()
      ->check(NumberIn(10, 1000, "mm"));
  p->add_option("--flavor", plate->flavor, "marlin or rrf: overrides the printer file's");
  AddMarlinMixingOption(p, plate->marlin_mixing);
  p->add_option("-o,--output", plate->output, "Output folder")->required()->check(NonEmptyPath());
  p->callback([plate] {
    OutputTransaction outputs;
    RunPlate(*plate);
    outputs.Commit();
  });

  auto render = std::make_shared<RenderArgs>();
  CLI::App* r = calibrate.add_subcommand(
      "render", "Draw the scan a nozzle file would give of the test plate (the simulated deposit)");
  r->add_option("--layout", render->layout, "layout.json of the plate")->required();
  r->add_option("--nozzle", render->nozzle, "Nozzle file; default: " + DefaultNozzlePath());
  r->add_option("--materials", render->materials,
                "Materials file (default: the layout's, else the default)");
  r->add_option("--dpi", render->dpi, "Scan resolution, dots per inch")
      ->capture_default_str()
      ->check(NumberIn(kMinScanDpi, kMaxScanDpi, "dpi"));
  r->add_option("-o,--output", render->output, "Scan PNG to write")
      ->required()
      ->check(NonEmptyPath());
  r->callback([render] {
    OutputTransaction outputs;
    RunRender(*render);
    outputs.Commit();
  });

  auto fit = std::make_shared<FitArgs>();
  CLI::App* f = calibrate.add_subcommand(
      "fit", "Fit the nozzle's dead and mixing volume from a scan or photo of the printed plate");
  f->add_option("SCAN", fit->scan, "Scan or photo of the plate (PNG or JPEG)")->required();
  f->add_option("--layout", fit->layout, "layout.json of the plate")->required();
  f->add_option("--materials", fit->materials,
                "Materials file (default: the layout's, else the default)");
  f->add_option("-o,--output", fit->output, "Nozzle file to write")
      ->required()
      ->check(NonEmptyPath());
  f->add_option("--report", fit->report,
                "Folder for fit.svg (measured and fitted profiles), fit.json, registration.png")
      ->check(NonEmptyPath());
  f->callback([fit] {
    OutputTransaction outputs;
    RunFit(*fit);
    outputs.Commit();
  });
}

}  // namespace fusedep::cli
