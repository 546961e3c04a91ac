#include "svg.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

namespace atnet::cli {
namespace {

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", v);
  return buf;
}

std::string escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else if (c == '&')
      o += "&amp;";
    else
      o += c;
  }
  return o;
}

}  // namespace

Svg::Svg(Eigen::Vector2d lo, Eigen::Vector2d hi, double width)
    : lo_(lo), width_(width), margin_(40.0) {
  Eigen::Vector2d span = (hi - lo).cwiseMax(1e-9);
  // Square world units; the page height follows the aspect ratio (within limits).
  scale_ = (width_ - 2 * margin_) / span.x();
  height_ = std::clamp(span.y() * scale_ + 2 * margin_, 200.0, 1400.0);
  scale_ = std::min(scale_, (height_ - 2 * margin_) / span.y());
  lo_ = lo;
}

Eigen::Vector2d Svg::page(const Eigen::Vector2d& w) const {
  return {margin_ + (w.x() - lo_.x()) * scale_, height_ - margin_ - (w.y() - lo_.y()) * scale_};
}

void Svg::dot(const Eigen::Vector2d& p, double r, const std::string& color, double opacity) {
  const auto q = page(p);
  body_ += "<circle cx=\"" + num(q.x()) + "\" cy=\"" + num(q.y()) + "\" r=\"" + num(r) +
           "\" fill=\"" + color + "\" fill-opacity=\"" + num(opacity) + "\"/>\n";
}

void Svg::line(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const std::string& color,
               double w, double opacity) {
  const auto p = page(a), q = page(b);
  body_ += "<line x1=\"" + num(p.x()) + "\" y1=\"" + num(p.y()) + "\" x2=\"" + num(q.x()) +
           "\" y2=\"" + num(q.y()) + "\" stroke=\"" + color + "\" stroke-width=\"" + num(w) +
           "\" stroke-opacity=\"" + num(opacity) + "\"/>\n";
}

void Svg::ellipse(const Eigen::Vector2d& c, double a, double b, double angle,
                  const std::string& color, double w, const std::string& dash) {
  const auto p = page(c);
  const double deg = -angle * 180.0 / std::numbers::pi;  // the page's y points down
  body_ += "<ellipse cx=\"" + num(p.x()) + "\" cy=\"" + num(p.y()) + "\" rx=\"" +
           num(std::max(a * scale_, 0.3)) + "\" ry=\"" + num(std::max(b * scale_, 0.3)) +
           "\" transform=\"rotate(" + num(deg) + " " + num(p.x()) + " " + num(p.y()) +
           ")\" fill=\"none\" stroke=\"" + color + "\" stroke-width=\"" + num(w) + "\"" +
           (dash.empty() ? "" : " stroke-dasharray=\"" + dash + "\"") + "/>\n";
}

void Svg::text(const Eigen::Vector2d& p, const std::string& s, double size,
               const std::string& color) {
  const auto q = page(p);
  body_ += "<text x=\"" + num(q.x() + 3) + "\" y=\"" + num(q.y() - 3) + "\" font-size=\"" +
           num(size) + "\" fill=\"" + color + "\" font-family=\"sans-serif\">" + escape(s) +
           "</text>\n";
}

void Svg::label(double x, double y, const std::string& s, double size) {
  body_ += "<text x=\"" + num(x) + "\" y=\"" + num(y) + "\" font-size=\"" + num(size) +
           "\" fill=\"#222\" font-family=\"sans-serif\">" + escape(s) + "</text>\n";
}

void Svg::scale_bar() {
  const double world = (width_ - 2 * margin_) / scale_ / 5.0;
  const double p10 = std::pow(10.0, std::floor(std::log10(world)));
  double len = p10;
  for (double m : {2.0, 5.0, 10.0})
    if (m * p10 <= world) len = m * p10;
  const double x0 = margin_, y0 = height_ - 12.0, x1 = x0 + len * scale_;
  body_ += "<line x1=\"" + num(x0) + "\" y1=\"" + num(y0) + "\" x2=\"" + num(x1) + "\" y2=\"" +
           num(y0) + "\" stroke=\"#000\" stroke-width=\"2\"/>\n";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", len);
  label(x1 + 6, y0 + 4, buf, 11);
}

std::string Svg::colour(double t) {
  static const double stops[5][3] = {{44, 123, 182}, {171, 217, 233}, {255, 255, 191}, {253, 174, 97}, {215, 25, 28}};
  t = std::clamp(std::isfinite(t) ? t : 0.0, 0.0, 1.0) * 4.0;
  const int i = std::min(3, static_cast<int>(t));
  const double f = t - i;
  char buf[16];
  std::snprintf(buf, sizeof buf, "#%02x%02x%02x",
                static_cast<int>(std::lround(stops[i][0] + f * (stops[i + 1][0] - stops[i][0]))),
                static_cast<int>(std::lround(stops[i][1] + f * (stops[i + 1][1] - stops[i][1]))),
                static_cast<int>(std::lround(stops[i][2] + f * (stops[i + 1][2] - stops[i][2]))));
  return buf;
}

void Svg::colour_bar(const std::string& low, const std::string& high, const std::string& caption) {
  const double w = 160, h = 10, x0 = width_ - margin_ - w - 50.0, y0 = height_ - 22.0;
  body_ += "<defs><linearGradient id=\"atnet-scale\">";
  for (int k = 0; k <= 4; ++k)
    body_ += "<stop offset=\"" + num(k / 4.0) + "\" stop-color=\"" + colour(k / 4.0) + "\"/>";
  body_ += "</linearGradient></defs>\n";
  body_ += "<rect x=\"" + num(x0) + "\" y=\"" + num(y0) + "\" width=\"" + num(w) + "\" height=\"" +
           num(h) + "\" fill=\"url(#atnet-scale)\" stroke=\"#666\" stroke-width=\"0.5\"/>\n";
  label(x0, y0 - 4, caption, 11);
  label(x0 - 6 - 6.5 * static_cast<double>(low.size()), y0 + 9, low, 11);
  label(x0 + w + 4, y0 + 9, high, 11);
}

std::string Svg::str() const {
  return "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + num(width_) + "\" height=\"" +
         num(height_) + "\" viewBox=\"0 0 " + num(width_) + " " + num(height_) + "\">\n" +
         "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n" + body_ + "</svg>\n";
}

}  // namespace atnet::cli
