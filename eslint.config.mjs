// The JavaScript linter of make test and make lint (eslint, pinned in package-lock.json).
// The pages' modules run in the browser, the tests and the client benchmark in node;
// vendored three.js and the font are not ours to lint.
import js from '@eslint/js';
import globals from 'globals';

export default [
  { ignores: ['**/vendor/**', 'node_modules/**', '.venv/**', 'tests/artifacts/**'] },
  js.configs.recommended,
  { rules: { 'no-unused-vars': ['error', { argsIgnorePattern: '^_', caughtErrors: 'none' }] } },
  {
    files: ['study/**/*.js'],
    languageOptions: { ecmaVersion: 2022, sourceType: 'module', globals: globals.browser },
  },
  {
    // The console's two classic scripts share the page's global scope: scene.js defines
    // SceneView, console.js uses it.
    files: ['study/console/static/*.js'],
    languageOptions: { sourceType: 'script' },
    rules: { 'no-unused-vars': ['error', { vars: 'local', argsIgnorePattern: '^_', caughtErrors: 'none' }] },
  },
  {
    files: ['study/console/static/console.js'],
    languageOptions: { globals: { ...globals.browser, SceneView: 'readonly' } },
  },
  {
    files: ['tests/**/*.mjs', 'benchmarks/**/*.mjs', 'eslint.config.mjs'],
    languageOptions: { ecmaVersion: 2022, sourceType: 'module', globals: globals.node },
  },
];
